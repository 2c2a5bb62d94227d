/*
 * sphnb_take_output(): an array of the last result handed to the caller,
 * who frees its allocator block; the context forgets it, so that neither
 * the next search nor sphnb_destroy() frees or reuses it.
 */
#include "internal.h"

#include <assert.h>

static const char *const output_names[] = {"counts", "pairs", "list offsets", "list indices",
                                           "pair flags", "pair images"};

sphnb_status sphnb_take_output(sphnb_context *ctx, sphnb_output which, void **data, void **block)
{
    assert(ctx && "sphnb_take_output: ctx is NULL");
    RETURN_ERROR_IF(!data || !block, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_take_output: data or block is NULL");
    *data = *block = NULL;
    RETURN_ERROR_IF((unsigned)which > SPHNB_OUTPUT_PAIR_IMAGES, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_take_output: unknown output %d", (int)which);
    /* The result shows the array the context owns, or the array is not there. */
    sphnb_result *res = &ctx->result;
    const void *shown = which == SPHNB_OUTPUT_COUNTS         ? (const void *)res->counts
                        : which == SPHNB_OUTPUT_PAIRS        ? (const void *)res->pairs
                        : which == SPHNB_OUTPUT_LIST_OFFSETS ? (const void *)res->list_offsets
                        : which == SPHNB_OUTPUT_LIST_INDICES ? (const void *)res->list_indices
                        : which == SPHNB_OUTPUT_PAIR_FLAGS   ? (const void *)res->pair_flags
                                                             : (const void *)res->pair_images;
    void *owned = which == SPHNB_OUTPUT_COUNTS         ? (void *)ctx->counts
                  : which == SPHNB_OUTPUT_PAIRS        ? (void *)ctx->pairs
                  : which == SPHNB_OUTPUT_LIST_OFFSETS ? (void *)ctx->list_offsets
                  : which == SPHNB_OUTPUT_LIST_INDICES ? (void *)ctx->list_indices
                  : which == SPHNB_OUTPUT_PAIR_FLAGS   ? (void *)ctx->pair_flags
                                                       : (void *)ctx->pair_images;
    RETURN_ERROR_IF(!shown || shown != owned, ctx, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_take_output: the last result holds no %s (not asked for, given to "
                    "a pair sink, already taken, or the search failed)",
                    output_names[which]);
    switch (which) {
    case SPHNB_OUTPUT_COUNTS: ctx->counts = NULL, res->counts = NULL; break;
    case SPHNB_OUTPUT_PAIRS: ctx->pairs = NULL, res->pairs = NULL; break;
    case SPHNB_OUTPUT_LIST_OFFSETS: ctx->list_offsets = NULL, res->list_offsets = NULL; break;
    case SPHNB_OUTPUT_LIST_INDICES: ctx->list_indices = NULL, res->list_indices = NULL; break;
    case SPHNB_OUTPUT_PAIR_FLAGS: ctx->pair_flags = NULL, res->pair_flags = NULL; break;
    case SPHNB_OUTPUT_PAIR_IMAGES: ctx->pair_images = NULL, res->pair_images = NULL; break;
    }
    *data = owned;
    *block = sphnb__block_of(owned);
    return SPHNB_OK;
}
