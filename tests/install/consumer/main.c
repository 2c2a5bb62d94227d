/* A program outside the sphnb tree: four particles on a line, spacing 1,
 * radius 1 -> pairs (0,1) (1,2) (2,3). Then the same particles labelled by
 * set (0 1 0 1) with the table "0:1, 1:0" read by sphnb_parse_table, and the
 * pair block taken over: every exported entry point of the installed
 * library that a front end needs. */
#include <sphnb/sphnb.h>
#include <stdio.h>
#include <stdlib.h>

int main(void)
{
    const double xyz[] = {0, 0, 0, 1, 0, 0, 2, 0, 0, 3, 0, 0};
    sphnb_config cfg;
    sphnb_config_init(&cfg); /* inline: records this program's sizeof(sphnb_config) */
    sphnb_context *ctx;
    if (sphnb_create(&cfg, &ctx) != SPHNB_OK) {
        fprintf(stderr, "%s\n", sphnb_create_error());
        return 1;
    }
    sphnb_positions pos = {xyz, 4, SPHNB_FLOAT64, 0};
    const sphnb_result *res;
    if (sphnb_search(ctx, &pos, 1.0, SPHNB_PAIRS, &res) != SPHNB_OK) {
        fprintf(stderr, "%s\n", sphnb_last_error(ctx));
        sphnb_destroy(ctx);
        return 1;
    }
    int ok = res->pair_count == 3 && res->pairs[0] == 0 && res->pairs[1] == 1 &&
             res->pairs[4] == 2 && res->pairs[5] == 3;

    const uint8_t set_of[4] = {0, 1, 0, 1};
    uint8_t active[4];
    char message[128];
    ok = ok && sphnb_parse_table("0:1, 1:0", NULL, 2, active, NULL, NULL, message,
                                 sizeof message) == SPHNB_OK;
    ok = ok && sphnb_search_labelled(ctx, &pos, set_of, 2, active, NULL, 1.0, SPHNB_PAIRS,
                                     &res) == SPHNB_OK;
    void *pairs = NULL, *block = NULL;
    ok = ok && res->pair_count == 3 &&
         sphnb_take_output(ctx, SPHNB_OUTPUT_PAIRS, &pairs, &block) == SPHNB_OK;
    printf("sphnb %s pairs=%llu %s\n", sphnb_version(), (unsigned long long)res->pair_count,
           ok ? "ok" : "WRONG");
    sphnb_destroy(ctx);
    ok = ok && ((const uint32_t *)pairs)[2] == 1 && ((const uint32_t *)pairs)[3] == 2;
    free(block); /* the default allocator: the block outlives the context */
    return ok ? 0 : 1;
}
