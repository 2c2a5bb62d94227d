/*
 * sphnb_parse_table(): the activation-table grammar that sphnb-search
 * --active and the ParaView filter's ActivePairs share. Every text that
 * either front end accepted before still reads the same.
 */
#include "test_common.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

/* Parses `text` for sets named `ids` and compares with the table given as
 * a string of '0'/'1', row after row. */
static void expect_table(const char *text, const int64_t *ids, int set_count,
                         sphnb_table_kind want_kind, const char *want, int want_unmatched)
{
    uint8_t active[SPHNB_MAX_SETS * SPHNB_MAX_SETS];
    memset(active, 7, sizeof active);
    sphnb_table_kind kind = (sphnb_table_kind)-1;
    int unmatched = -1;
    char message[256];
    sphnb_status st =
        sphnb_parse_table(text, ids, set_count, active, &kind, &unmatched, message, sizeof message);
    if (st != SPHNB_OK) fail_msg("'%s': %s: %s", text, sphnb_status_string(st), message);
    assert_int_equal(kind, want_kind);
    assert_int_equal(unmatched, want_unmatched);
    if (!want_unmatched) assert_string_equal(message, "");
    for (int k = 0; k < set_count * set_count; k++)
        if (active[k] != (want[k] == '1'))
            fail_msg("'%s': active[%d] is %d, expected %c", text, k, active[k], want[k]);
    assert_int_equal(active[set_count * set_count], 7); /* nothing written past the table */
}

static void expect_error(const char *text, const char *needle)
{
    uint8_t active[4] = {7, 7, 7, 7};
    char message[256];
    assert_int_equal(sphnb_parse_table(text, NULL, 2, active, NULL, NULL, message, sizeof message),
                     SPHNB_ERR_INVALID_ARGUMENT);
    if (!strstr(message, needle)) fail_msg("'%s': message '%s' lacks '%s'", text, message, needle);
    for (int k = 0; k < 4; k++) assert_int_equal(active[k], 7); /* left alone */
}

static void test_keywords(void **state)
{
    (void)state;
    expect_table(NULL, NULL, 2, SPHNB_TABLE_DEFAULT, "1111", 0);
    expect_table("", NULL, 2, SPHNB_TABLE_DEFAULT, "1111", 0);
    expect_table("  ,; ", NULL, 2, SPHNB_TABLE_DEFAULT, "1111", 0);
    expect_table("auto", NULL, 2, SPHNB_TABLE_DEFAULT, "1111", 0);
    expect_table("Auto", NULL, 2, SPHNB_TABLE_DEFAULT, "1111", 0);
    expect_table("(auto)", NULL, 2, SPHNB_TABLE_DEFAULT, "1111", 0);
    expect_table(" All ", NULL, 2, SPHNB_TABLE_ALL, "1111", 0);
    expect_table("ALL", NULL, 2, SPHNB_TABLE_ALL, "1111", 0);
}

/* What sphnb-search --active accepted: Q:C[,Q:C...], a trailing comma,
 * blanks after the colon (strtol skipped them). */
static void test_cli_texts(void **state)
{
    (void)state;
    expect_table("0:0,0:1,1:0,0:2", NULL, 3, SPHNB_TABLE_LIST, "111100000", 0);
    expect_table("2:1", NULL, 3, SPHNB_TABLE_LIST, "000000010", 0);
    expect_table("0:0,1:1,2:2", NULL, 3, SPHNB_TABLE_LIST, "100010001", 0);
    expect_table("0:1,", NULL, 2, SPHNB_TABLE_LIST, "0100", 0);
    expect_table("0: 1,1:+0", NULL, 2, SPHNB_TABLE_LIST, "0110", 0);
}

/* What the ParaView filter's ActivePairs accepted: separators , ; blanks,
 * *, ids that are data values (Type, Mk), negative ones too. */
static void test_plugin_texts(void **state)
{
    (void)state;
    const int64_t mk[3] = {5, 7, 9};
    expect_table("5:7; 9:*", mk, 3, SPHNB_TABLE_LIST, "010" "000" "111", 0);
    expect_table("5:5\t5:7\n7:5", mk, 3, SPHNB_TABLE_LIST, "110" "100" "000", 0);
    expect_table("*:*", mk, 3, SPHNB_TABLE_LIST, "111111111", 0);
    expect_table("1:*", NULL, 2, SPHNB_TABLE_LIST, "0011", 0);
    const int64_t neg[2] = {-1, 3};
    expect_table("-1:3", neg, 2, SPHNB_TABLE_LIST, "0100", 0);
}

static void test_unmatched_ids(void **state)
{
    (void)state;
    const int64_t mk[3] = {5, 7, 9};
    uint8_t active[9];
    int unmatched = 0;
    char message[256];
    assert_int_equal(sphnb_parse_table("5:7, 9:*, 4:5, 5:8", mk, 3, active, NULL, &unmatched,
                                       message, sizeof message),
                     SPHNB_OK);
    assert_int_equal(unmatched, 2);
    assert_string_equal(message, "4:5 names no set 4; 5:8 names no set 8");
    assert_int_equal(active[0 * 3 + 1], 1);
    assert_int_equal(active[2 * 3 + 0] + active[2 * 3 + 1] + active[2 * 3 + 2], 3);
    assert_int_equal(active[0], 0);
    /* an id too large for any set */
    assert_int_equal(sphnb_parse_table("0:99999999999999999999999", NULL, 2, active, NULL,
                                       &unmatched, message, sizeof message),
                     SPHNB_OK);
    assert_int_equal(unmatched, 1);
    assert_non_null(strstr(message, "names no set 99999999999999999999999"));
    /* sphnb-search's range check is an unmatched id */
    assert_int_equal(sphnb_parse_table("0:7", NULL, 3, active, NULL, &unmatched, message,
                                       sizeof message),
                     SPHNB_OK);
    assert_int_equal(unmatched, 1);
    assert_string_equal(message, "0:7 names no set 7");
}

static void test_errors(void **state)
{
    (void)state;
    expect_error("0-1", "not '0-1' (at character 1)");
    expect_error("0:0, 0:1 x", "not 'x' (at character 10)");
    expect_error("0:", "not '0:'");
    expect_error(":1", "not ':1'");
    expect_error("0:1:2", "not '0:1:2'");
    expect_error("auto all", "not 'auto'");
    expect_error("a:b", "expected Auto, All, or query:candidate pairs");
    uint8_t active[4];
    char message[64];
    assert_int_equal(sphnb_parse_table("0:0", NULL, 0, active, NULL, NULL, message, sizeof message),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_non_null(strstr(message, "set_count"));
    assert_int_equal(sphnb_parse_table("0:0", NULL, 1, NULL, NULL, NULL, NULL, 0),
                     SPHNB_ERR_INVALID_ARGUMENT);
    /* a short message buffer is cut, not overrun */
    char tiny[8];
    assert_int_equal(sphnb_parse_table("0-1", NULL, 2, active, NULL, NULL, tiny, sizeof tiny),
                     SPHNB_ERR_INVALID_ARGUMENT);
    assert_int_equal(strlen(tiny), sizeof tiny - 1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_keywords),     cmocka_unit_test(test_cli_texts),
        cmocka_unit_test(test_plugin_texts), cmocka_unit_test(test_unmatched_ids),
        cmocka_unit_test(test_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
