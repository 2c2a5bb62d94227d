/*
 * sphnb_config and its binary compatibility.
 *
 * A caller's sphnb_config may be any version of the struct: `size` says how
 * many bytes it has. Fields are only appended, so the first `size` bytes of
 * the caller's struct are the first `size` bytes of this library's, and the
 * fields beyond them take their defaults.
 *
 *   1. init     sphnb_config_init_size() writes the defaults of the fields
 *               the caller's struct has (never more than `size` bytes)
 *   2. check    a size is valid when some version of the struct can have it:
 *               from SPHNB_CONFIG_MIN_SIZE to sizeof(sphnb_config), ending
 *               just after a field, on a multiple of the struct's alignment
 *               (sizeof of a struct that ends there)
 *   3. resolve  sphnb__config_resolve() copies the caller's prefix over the
 *               defaults into a full struct, which the context keeps
 */
#include "internal.h"

#include <stdalign.h>
#include <stdio.h>
#include <string.h>

static void config_defaults(sphnb_config *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->size = sizeof *cfg;
    cfg->backend = SPHNB_BACKEND_AUTO;
    cfg->threads = 0;
    cfg->output_limit_bytes = 0;
    cfg->glsl_device = -1;
    cfg->glsl_row_width = 64;
    cfg->glsl_capped = 0;
    cfg->skin = 0.0;
}

#define FIELD_END(f) (offsetof(sphnb_config, f) + sizeof(((sphnb_config *)0)->f))

/* 1 when a struct of `size` bytes can be a version of sphnb_config. */
static int config_size_valid(size_t size)
{
    static const size_t ends[] = {
        FIELD_END(allocator),      FIELD_END(progress),       FIELD_END(progress_user),
        FIELD_END(glsl_device),    FIELD_END(glsl_row_width), FIELD_END(glsl_capped),
        FIELD_END(skin),
    };
    if (size % alignof(sphnb_config) != 0) return 0;
    for (size_t k = 0; k < sizeof ends / sizeof ends[0]; k++) {
        /* the struct's size is the end of its last field, rounded up */
        size_t rounded = (ends[k] + alignof(sphnb_config) - 1) / alignof(sphnb_config) *
                         alignof(sphnb_config);
        if (size == rounded) return 1;
    }
    return 0;
}

sphnb_status sphnb_config_init_size(sphnb_config *cfg, size_t size)
{
    RETURN_ERROR_IF(!cfg, NULL, SPHNB_ERR_INVALID_ARGUMENT, "sphnb_config_init: cfg is NULL");
    RETURN_ERROR_IF(!config_size_valid(size), NULL, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_config_init: a config of %zu bytes is no version of sphnb_config "
                    "(this library's has %zu)",
                    size, sizeof(sphnb_config));
    sphnb_config full;
    config_defaults(&full);
    full.size = size;
    memcpy(cfg, &full, size);
    return SPHNB_OK;
}

sphnb_status sphnb__config_resolve(const sphnb_config *cfg, sphnb_config *out)
{
    config_defaults(out);
    if (!cfg) return SPHNB_OK;
    RETURN_ERROR_IF(cfg->size > sizeof(sphnb_config), NULL, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_create: cfg->size is %zu but this library's sphnb_config has %zu "
                    "bytes: the program was compiled against a newer sphnb.h than the library",
                    cfg->size, sizeof(sphnb_config));
    RETURN_ERROR_IF(!config_size_valid(cfg->size), NULL, SPHNB_ERR_INVALID_ARGUMENT,
                    "sphnb_create: cfg->size is %zu, which no version of sphnb_config has "
                    "(%zu .. %zu bytes here): fill the config with sphnb_config_init()",
                    cfg->size, (size_t)SPHNB_CONFIG_MIN_SIZE, sizeof(sphnb_config));
    memcpy(out, cfg, cfg->size);
    out->size = sizeof *out;
    return SPHNB_OK;
}
