/* A program outside the sphnb tree: four particles on a line, spacing 1,
 * radius 1 -> pairs (0,1) (1,2) (2,3). */
#include <sphnb/sphnb.h>
#include <stdio.h>

int main(void)
{
    const double xyz[] = {0, 0, 0, 1, 0, 0, 2, 0, 0, 3, 0, 0};
    sphnb_context *ctx;
    if (sphnb_create(NULL, &ctx) != SPHNB_OK) {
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
    printf("sphnb %s pairs=%llu %s\n", sphnb_version(), (unsigned long long)res->pair_count,
           ok ? "ok" : "WRONG");
    sphnb_destroy(ctx);
    return ok ? 0 : 1;
}
