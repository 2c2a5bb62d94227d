/*
 * sphnb_parse_table(): the one grammar of the activation table that the
 * front ends (sphnb-search --active, the ParaView filter's ActivePairs)
 * read, so that both accept the same text:
 *
 *   table   := sep* [ keyword | item { sep+ item } ] sep*
 *   keyword := "auto" | "(auto)" | "all"              (any case)
 *   item    := id blank* ":" blank* id                (query : candidate)
 *   id      := [+-]digits | "*"                       (* = every set)
 *   sep     := "," | ";" | blank      blank := space, tab, CR, LF
 *
 *   1. keyword  empty text or "auto": the caller's default (all on here);
 *               "all": every combination
 *   2. items    each item switches q -> c on for every set q named by the
 *               query id and every set c named by the candidate id; an id
 *               that names no set is counted and reported, not an error
 */
#include "internal.h"

#include <ctype.h>
#include <stdio.h>
#include <string.h>

static int is_blank(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
static int is_sep(char c) { return is_blank(c) || c == ',' || c == ';'; }

/* The keyword that the whole text is (between separators), or NULL. */
static const char *keyword_of(const char *text)
{
    static const char *const words[] = {"auto", "(auto)", "all"};
    while (is_sep(*text)) text++;
    size_t len = 0;
    while (text[len] && !is_sep(text[len])) len++;
    for (const char *p = text + len; *p; p++)
        if (!is_sep(*p)) return NULL; /* more than one token */
    for (size_t w = 0; w < sizeof words / sizeof words[0]; w++) {
        if (strlen(words[w]) != len) continue;
        size_t k = 0;
        while (k < len && tolower((unsigned char)text[k]) == words[w][k]) k++;
        if (k == len) return words[w];
    }
    return NULL;
}

typedef struct table_id {
    int any;       /* "*" */
    int fits;      /* the value fits int64 (else it names no set) */
    int64_t value;
} table_id;

/* Reads an id at *p; 0 when there is none. */
static int read_id(const char **p, table_id *id)
{
    const char *s = *p;
    memset(id, 0, sizeof *id);
    if (*s == '*') {
        id->any = 1;
        *p = s + 1;
        return 1;
    }
    int negative = *s == '-';
    if (*s == '+' || *s == '-') s++;
    if (!isdigit((unsigned char)*s)) return 0;
    uint64_t v = 0;
    id->fits = 1;
    for (; isdigit((unsigned char)*s); s++) {
        unsigned d = (unsigned)(*s - '0');
        if (v > (UINT64_MAX - d) / 10) id->fits = 0;
        v = v * 10 + d;
        if (v > (uint64_t)INT64_MAX + (negative ? 1u : 0u)) id->fits = 0;
    }
    if (id->fits)
        id->value = negative ? (v == (uint64_t)INT64_MAX + 1u ? INT64_MIN : -(int64_t)v)
                             : (int64_t)v;
    *p = s;
    return 1;
}

static int id_names(const table_id *id, const int64_t *set_ids, int s)
{
    if (id->any) return 1;
    return id->fits && (set_ids ? set_ids[s] : (int64_t)s) == id->value;
}

static void append(char *message, size_t capacity, const char *fmt, const char *item, int len,
                   const char *id, int id_len)
{
    if (!message || capacity == 0) return;
    size_t used = strlen(message);
    if (used + 1 >= capacity) return;
    snprintf(message + used, capacity - used, fmt, len, item, id_len, id);
}

sphnb_status sphnb_parse_table(const char *text, const int64_t *set_ids, int set_count,
                               uint8_t *active, sphnb_table_kind *kind, int *unmatched,
                               char *message, size_t capacity)
{
    if (message && capacity) message[0] = '\0';
    if (kind) *kind = SPHNB_TABLE_DEFAULT;
    if (unmatched) *unmatched = 0;
    if (!active || set_count < 1 || set_count > SPHNB_MAX_SETS) {
        if (message && capacity)
            snprintf(message, capacity,
                     "sphnb_parse_table: %s", !active ? "active is NULL"
                                                      : "set_count must be 1 .. 32");
        return SPHNB_ERR_INVALID_ARGUMENT;
    }
    const size_t cells = (size_t)set_count * (size_t)set_count;
    if (!text) text = "";
    const char *word = keyword_of(text);
    int only_seps = 1;
    for (const char *p = text; *p; p++)
        if (!is_sep(*p)) only_seps = 0;
    if (word || only_seps) {
        memset(active, 1, cells);
        if (kind) *kind = word && strcmp(word, "all") == 0 ? SPHNB_TABLE_ALL : SPHNB_TABLE_DEFAULT;
        return SPHNB_OK;
    }
    /* Items: read them all first, so that a bad one leaves `active` alone. */
    uint8_t table[SPHNB_MAX_SETS * SPHNB_MAX_SETS];
    memset(table, 0, cells);
    int missing = 0;
    const char *p = text;
    while (*p) {
        while (is_sep(*p)) p++;
        if (!*p) break;
        const char *item = p;
        table_id q, c;
        int ok = read_id(&p, &q);
        while (ok && is_blank(*p)) p++;
        ok = ok && *p == ':';
        if (ok) p++;
        while (ok && is_blank(*p)) p++;
        ok = ok && read_id(&p, &c) && (!*p || is_sep(*p));
        if (!ok) {
            const char *end = item;
            while (*end && !is_sep(*end)) end++;
            if (message && capacity)
                snprintf(message, capacity,
                         "expected Auto, All, or query:candidate pairs of set ids such as "
                         "'0:0, 0:1, 1:0' (* = every set), not '%.*s' (at character %d)",
                         (int)(end - item), item, (int)(item - text) + 1);
            return SPHNB_ERR_INVALID_ARGUMENT;
        }
        int q_found = 0, c_found = 0;
        for (int qs = 0; qs < set_count; qs++) {
            if (!id_names(&q, set_ids, qs)) continue;
            q_found = 1;
            for (int cs = 0; cs < set_count; cs++)
                if (id_names(&c, set_ids, cs)) {
                    c_found = 1;
                    table[qs * set_count + cs] = 1;
                }
        }
        if (!q_found || !c_found) {
            /* the id that names no set: the query's, else the candidate's */
            const char *colon = strchr(item, ':');
            const char *id = item;
            int id_len = (int)(colon - item);
            if (q_found) {
                id = colon + 1;
                while (is_blank(*id)) id++;
                id_len = (int)(p - id);
            }
            while (id_len > 0 && is_blank(id[id_len - 1])) id_len--;
            append(message, capacity, missing ? "; %.*s names no set %.*s" : "%.*s names no set %.*s",
                   item, (int)(p - item), id, id_len);
            missing++;
        }
    }
    memcpy(active, table, cells);
    if (kind) *kind = SPHNB_TABLE_LIST;
    if (unmatched) *unmatched = missing;
    return SPHNB_OK;
}
