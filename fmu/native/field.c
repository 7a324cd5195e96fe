/* squeal native FMU, the field reader (field.h): .npy and CSV field files as squeal_model.io.parse_field
 * reads them. */
#include <ctype.h>
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "field.h"

/* -- field files: exactly what squeal_model.io.parse_field reads ---------------------------
 * A .npy file (numpy.load with allow_pickle=False: format versions 1.0, 2.0 and 3.0, a header that is a
 * Python dict literal of exactly 'descr', 'fortran_order' and 'shape', numeric dtypes of either byte
 * order, C or Fortran order, trailing bytes ignored) or UTF-8 CSV text (rows split as str.splitlines,
 * blank and '#' rows skipped, cells split at ',' and ';', each cell a Python float literal), then the
 * checks of squeal_model.fields.validate_field, with the core's messages. */

/* The length of the Unicode whitespace character (str.isspace) at p, or 0. */
static size_t sq_uspace(const unsigned char *p, size_t n) {
    if (n == 0) return 0;
    if (p[0] == ' ' || (p[0] >= 0x09 && p[0] <= 0x0d) || (p[0] >= 0x1c && p[0] <= 0x1f)) return 1;
    if (n >= 2 && p[0] == 0xc2 && (p[1] == 0x85 || p[1] == 0xa0)) return 2;
    if (n >= 3 && p[0] == 0xe1 && p[1] == 0x9a && p[2] == 0x80) return 3; /* U+1680 */
    if (n >= 3 && p[0] == 0xe2 && p[1] == 0x80 && ((p[2] >= 0x80 && p[2] <= 0x8a) || p[2] == 0xa8 || p[2] == 0xa9 ||
                                                   p[2] == 0xaf))
        return 3; /* U+2000..200A, U+2028, U+2029, U+202F */
    if (n >= 3 && p[0] == 0xe2 && p[1] == 0x81 && p[2] == 0x9f) return 3; /* U+205F */
    if (n >= 3 && p[0] == 0xe3 && p[1] == 0x80 && p[2] == 0x80) return 3; /* U+3000 */
    return 0;
}

/* The length of the line break (str.splitlines) at p, or 0. */
static size_t sq_linebreak(const unsigned char *p, size_t n) {
    if (n == 0) return 0;
    if (p[0] == '\r') return (n >= 2 && p[1] == '\n') ? 2 : 1;
    if (p[0] == '\n' || p[0] == 0x0b || p[0] == 0x0c || (p[0] >= 0x1c && p[0] <= 0x1e)) return 1;
    if (n >= 2 && p[0] == 0xc2 && p[1] == 0x85) return 2;
    if (n >= 3 && p[0] == 0xe2 && p[1] == 0x80 && (p[2] == 0xa8 || p[2] == 0xa9)) return 3;
    return 0;
}

/* Whether text is valid UTF-8 (Python's strict decoder: no overlong forms, surrogates or > U+10FFFF). */
static int sq_utf8_valid(const unsigned char *p, size_t n) {
    size_t k = 0;
    while (k < n) {
        unsigned char c = p[k];
        size_t len, j;
        unsigned long cp;
        if (c < 0x80) {
            k++;
            continue;
        }
        if (c >= 0xc2 && c <= 0xdf) len = 2, cp = c & 0x1f;
        else if (c >= 0xe0 && c <= 0xef) len = 3, cp = c & 0x0f;
        else if (c >= 0xf0 && c <= 0xf4) len = 4, cp = c & 0x07;
        else return 0;
        if (k + len > n) return 0;
        for (j = 1; j < len; j++) {
            if ((p[k + j] & 0xc0) != 0x80) return 0;
            cp = (cp << 6) | (p[k + j] & 0x3f);
        }
        if ((len == 3 && (cp < 0x800 || (cp >= 0xd800 && cp <= 0xdfff))) || (len == 4 && (cp < 0x10000 || cp > 0x10ffff)))
            return 0;
        k += len;
    }
    return 1;
}

/* Python's repr of the UTF-8 text p[0..n) (ASCII exactly; other characters as they are, C1 controls escaped). */
static void sq_repr(const unsigned char *p, size_t n, char *out, size_t cap) {
    size_t k, used = 0;
    int has_single = memchr(p, '\'', n) != NULL, has_double = memchr(p, '"', n) != NULL;
    char quote = (has_single && !has_double) ? '"' : '\'';
    if (cap < 8) return;
    out[used++] = quote;
    for (k = 0; k < n && used + 8 < cap; k++) {
        unsigned char c = p[k];
        if (c == '\\' || c == (unsigned char)quote) {
            out[used++] = '\\';
            out[used++] = (char)c;
        } else if (c == '\t' || c == '\n' || c == '\r') {
            out[used++] = '\\';
            out[used++] = c == '\t' ? 't' : c == '\n' ? 'n' : 'r';
        } else if (c < 0x20 || c == 0x7f) {
            used += (size_t)snprintf(out + used, cap - used, "\\x%02x", c);
        } else if (c == 0xc2 && k + 1 < n && p[k + 1] >= 0x80 && p[k + 1] <= 0xa0) {
            used += (size_t)snprintf(out + used, cap - used, "\\x%02x", p[k + 1]);
            k++;
        } else {
            out[used++] = (char)c;
        }
    }
    if (k < n && used + 4 < cap) out[used++] = '.', out[used++] = '.', out[used++] = '.';
    out[used++] = quote;
    out[used] = '\0';
}

static int sq_lower_eq(const unsigned char *p, size_t n, const char *word) {
    size_t k;
    if (strlen(word) != n) return 0;
    for (k = 0; k < n; k++) {
        unsigned char c = p[k];
        if (c >= 'A' && c <= 'Z') c = (unsigned char)(c - 'A' + 'a');
        if (c != (unsigned char)word[k]) return 0;
    }
    return 1;
}

/* Digits with single underscores between them, from p (Python's float grammar); the count of chars. */
static size_t sq_digits(const unsigned char *p, size_t n, char *copy, size_t *used) {
    size_t k = 0;
    if (n == 0 || p[0] < '0' || p[0] > '9') return 0;
    while (k < n) {
        if (p[k] >= '0' && p[k] <= '9') {
            copy[(*used)++] = (char)p[k++];
        } else if (p[k] == '_' && k + 1 < n && p[k + 1] >= '0' && p[k + 1] <= '9') {
            k++;
        } else {
            break;
        }
    }
    return k;
}

/* float(cell) of Python for one CSV cell: 1 and *value, or 0 when Python raises ValueError. */
static int sq_parse_float(const unsigned char *p, size_t n, double *value) {
    size_t a = 0, z = n, k, used = 0, d;
    char stack[256], *copy = stack;
    int ok = 0;
    for (;;) { /* strip Unicode whitespace on both sides */
        size_t w = sq_uspace(p + a, z - a);
        if (w == 0) break;
        a += w;
    }
    while (z > a) {
        size_t w = 0, back;
        for (back = 1; back <= 3 && back <= z - a; back++)
            if (sq_uspace(p + z - back, back) == back) w = back;
        if (w == 0) break;
        z -= w;
    }
    p += a;
    n = z - a;
    if (n == 0) return 0;
    if (n + 2 > sizeof stack) {
        copy = (char *)malloc(n + 2);
        if (copy == NULL) return 0;
    }
    k = 0;
    if (p[0] == '+' || p[0] == '-') copy[used++] = (char)p[k++];
    if (sq_lower_eq(p + k, n - k, "inf") || sq_lower_eq(p + k, n - k, "infinity")) {
        *value = (used && copy[0] == '-') ? -HUGE_VAL : HUGE_VAL;
        ok = 1;
    } else if (sq_lower_eq(p + k, n - k, "nan")) {
        *value = NAN;
        ok = 1;
    } else {
        size_t whole = sq_digits(p + k, n - k, copy, &used), frac = 0;
        k += whole;
        if (k < n && p[k] == '.') {
            copy[used++] = '.';
            k++;
            frac = sq_digits(p + k, n - k, copy, &used);
            k += frac;
        }
        if (whole + frac > 0) {
            ok = 1;
            if (k < n && (p[k] == 'e' || p[k] == 'E')) {
                copy[used++] = 'e';
                k++;
                if (k < n && (p[k] == '+' || p[k] == '-')) copy[used++] = (char)p[k++];
                d = sq_digits(p + k, n - k, copy, &used);
                if (d == 0) ok = 0;
                k += d;
            }
            if (k != n) ok = 0;
        }
        if (ok) {
            copy[used] = '\0';
            *value = strtod(copy, NULL); /* a plain decimal literal now: strtod rounds it as Python does */
        }
    }
    if (copy != stack) free(copy);
    return ok;
}

static int sq_compare_ll(const void *a, const void *b) {
    long long x = *(const long long *)a, y = *(const long long *)b;
    return (x > y) - (x < y);
}

/* The shape check of validate_field for a 2-D field of rows x width. */
static int sq_check_shape(const long long *shape, int ndim, const sq_params *p, char *msg) {
    char text[SQ_MSG / 2];
    size_t used = 0;
    int k;
    if (ndim == 2 && shape[0] == p->nz && shape[1] == p->nx) return SQ_OK;
    used += (size_t)snprintf(text + used, sizeof text - used, "(");
    for (k = 0; k < ndim && used < sizeof text; k++)
        used += (size_t)snprintf(text + used, sizeof text - used, "%s%lld", k ? ", " : "", shape[k]);
    if (used < sizeof text) snprintf(text + used, sizeof text - used, ndim == 1 ? ",)" : ")");
    snprintf(msg, SQ_MSG,
             "field has shape %s, expected (nz, nx) = (%lld, %lld): nz rows along z, nx columns along x with column 0 "
             "at the leading edge",
             text, p->nz, p->nx);
    return SQ_EFIELD;
}

static int sq_parse_csv(const unsigned char *text, size_t n, const sq_params *p, double **out, const char *name,
                        char *msg) {
    size_t pos = 0, cap = 1024, count = 0, nwidths = 0, wcap = 16;
    long long rows = 0, width = -1;
    double *v;
    long long *widths;
    if (!sq_utf8_valid(text, n)) {
        snprintf(msg, SQ_MSG, "%s: neither a .npy file nor UTF-8 CSV text", name);
        return SQ_EFIELD;
    }
    if (n >= 3 && text[0] == 0xEF && text[1] == 0xBB && text[2] == 0xBF) pos = 3; /* utf-8-sig */
    v = (double *)malloc(cap * sizeof(double));
    widths = (long long *)malloc(wcap * sizeof(long long));
    if (v == NULL || widths == NULL) {
        free(v);
        free(widths);
        snprintf(msg, SQ_MSG, "out of memory reading %s", name);
        return SQ_ENOMEM;
    }
    while (pos < n) {
        size_t end = pos, next, k, known;
        long long cells = 0;
        while (end < n && sq_linebreak(text + end, n - end) == 0) end++;
        next = end < n ? end + sq_linebreak(text + end, n - end) : n;
        k = pos;
        for (;;) {
            size_t w = sq_uspace(text + k, end - k);
            if (w == 0) break;
            k += w;
        }
        if (k < end && text[k] != '#') { /* a row: not blank, not a comment */
            size_t c = pos;
            rows++;
            for (;;) {
                size_t e = c;
                double d;
                while (e < end && text[e] != ',' && text[e] != ';') e++;
                if (!sq_parse_float(text + c, e - c, &d)) {
                    char cell[SQ_MSG / 3];
                    sq_repr(text + c, e - c, cell, sizeof cell);
                    snprintf(msg, SQ_MSG,
                             "%.200s: CSV row %lld has a value that is not a number (could not convert string to float: %.160s)",
                             name, rows, cell);
                    free(v);
                    free(widths);
                    return SQ_EFIELD;
                }
                if (count == cap) {
                    double *w = (double *)realloc(v, 2 * cap * sizeof(double));
                    if (w == NULL) {
                        free(v);
                        free(widths);
                        snprintf(msg, SQ_MSG, "out of memory reading %s", name);
                        return SQ_ENOMEM;
                    }
                    v = w;
                    cap *= 2;
                }
                v[count++] = d;
                cells++;
                if (e >= end) break;
                c = e + 1;
            }
            for (known = 0; known < nwidths && widths[known] != cells; known++) {
            }
            if (known == nwidths) {
                if (nwidths == wcap) {
                    long long *w = (long long *)realloc(widths, 2 * wcap * sizeof(long long));
                    if (w == NULL) {
                        free(v);
                        free(widths);
                        snprintf(msg, SQ_MSG, "out of memory reading %s", name);
                        return SQ_ENOMEM;
                    }
                    widths = w;
                    wcap *= 2;
                }
                widths[nwidths++] = cells;
            }
            width = cells;
        }
        pos = next;
    }
    if (rows == 0) {
        snprintf(msg, SQ_MSG, "%s: the CSV file is empty; expected %lld rows of %lld values (Pa)", name, p->nz, p->nx);
        free(v);
        free(widths);
        return SQ_EFIELD;
    }
    if (nwidths > 1) {
        char list[SQ_MSG / 2];
        size_t used = 0, k;
        qsort(widths, nwidths, sizeof widths[0], sq_compare_ll);
        for (k = 0; k < nwidths && used < sizeof list; k++)
            used += (size_t)snprintf(list + used, sizeof list - used, "%s%lld", k ? ", " : "", widths[k]);
        snprintf(msg, SQ_MSG, "%.200s: CSV rows have different numbers of values ([%.200s]); expected %lld each", name, list,
                 p->nx);
        free(v);
        free(widths);
        return SQ_EFIELD;
    }
    free(widths);
    {
        long long shape[2];
        shape[0] = rows;
        shape[1] = width;
        if (sq_check_shape(shape, 2, p, msg) != SQ_OK) {
            free(v);
            return SQ_EFIELD;
        }
    }
    *out = v;
    return SQ_OK;
}

/* -- the .npy header: a Python dict literal (ast.literal_eval), as numpy.lib.format reads it */
typedef struct {
    const unsigned char *p;
    size_t n, k;
} sq_lex;

static void sq_lex_space(sq_lex *x) {
    while (x->k < x->n && (x->p[x->k] == ' ' || x->p[x->k] == '\t' || x->p[x->k] == '\n' || x->p[x->k] == '\r' ||
                           x->p[x->k] == '\f' || x->p[x->k] == '\v'))
        x->k++;
}

static int sq_lex_char(sq_lex *x, char c) {
    sq_lex_space(x);
    if (x->k < x->n && x->p[x->k] == (unsigned char)c) {
        x->k++;
        return 1;
    }
    return 0;
}

/* A string literal without escapes into buf; 0 when there is none. */
static int sq_lex_string(sq_lex *x, char *buf, size_t cap) {
    unsigned char q;
    size_t start, len;
    sq_lex_space(x);
    if (x->k >= x->n || (x->p[x->k] != '\'' && x->p[x->k] != '"')) return 0;
    q = x->p[x->k++];
    start = x->k;
    while (x->k < x->n && x->p[x->k] != q) {
        if (x->p[x->k] == '\\' || x->p[x->k] == '\n' || x->p[x->k] == '\r' || x->p[x->k] >= 0x80) return 0;
        x->k++;
    }
    if (x->k >= x->n) return 0;
    len = x->k - start;
    x->k++;
    if (len >= cap) return 0;
    memcpy(buf, x->p + start, len);
    buf[len] = '\0';
    return 1;
}

/* A Python int literal (decimal, optional sign, single underscores; no leading zeros but 0...0). */
static int sq_lex_int(sq_lex *x, long long *value) {
    int neg = 0, zero_lead;
    size_t start;
    unsigned long long v = 0;
    sq_lex_space(x);
    while (x->k < x->n && (x->p[x->k] == '-' || x->p[x->k] == '+')) {
        neg ^= x->p[x->k] == '-';
        x->k++;
        sq_lex_space(x);
    }
    if (x->k >= x->n || x->p[x->k] < '0' || x->p[x->k] > '9') return 0;
    start = x->k;
    zero_lead = x->p[x->k] == '0';
    while (x->k < x->n) {
        unsigned char c = x->p[x->k];
        if (c >= '0' && c <= '9') {
            if (zero_lead && c != '0') return 0;
            if (v > (9223372036854775807ull - (unsigned)(c - '0')) / 10) return 0; /* beyond int64: not ours */
            v = v * 10 + (unsigned)(c - '0');
            x->k++;
        } else if (c == '_' && x->k + 1 < x->n && x->p[x->k + 1] >= '0' && x->p[x->k + 1] <= '9') {
            x->k++;
        } else {
            break;
        }
    }
    if (x->k < x->n && (isalpha(x->p[x->k]) || x->p[x->k] == '.' || x->p[x->k] == '_')) return 0;
    (void)start;
    *value = neg ? -(long long)v : (long long)v;
    return 1;
}

static int sq_lex_word(sq_lex *x, const char *word) {
    size_t len = strlen(word);
    sq_lex_space(x);
    if (x->k + len <= x->n && memcmp(x->p + x->k, word, len) == 0 &&
        (x->k + len == x->n || !(isalnum(x->p[x->k + len]) || x->p[x->k + len] == '_'))) {
        x->k += len;
        return 1;
    }
    return 0;
}

#define SQ_MAX_DIMS 32

/* dtype of a descr string: kind ('f', 'i', 'u', 'b', 'c', or 'x' for another numpy dtype), size, big-endian. */
static int sq_descr(const char *d, char *kind, int *size, int *big) {
    static const char codes[] = "dfebBhHiIlLqQ?g";
    static const char kinds[] = "fffiuiuiuiuiubf";
    static const int sizes[] = {8, 4, 2, 1, 1, 2, 2, 4, 4, 8, 8, 8, 8, 1, 16};
    const char *c;
    char *end;
    long s;
    *big = 0;
    if (*d == '<' || *d == '>' || *d == '|' || *d == '=') *big = *d++ == '>';
    if (d[0] != '\0' && d[1] == '\0' && (c = strchr(codes, d[0])) != NULL) {
        *kind = kinds[c - codes];
        *size = sizes[c - codes];
        return 1;
    }
    if (d[0] == '\0' || strchr("fiubc", d[0]) == NULL || d[1] < '0' || d[1] > '9') {
        *kind = 'x';
        return d[0] == 'O' && d[1] == '\0' ? 2 : 0; /* 2: an object array */
    }
    s = strtol(d + 1, &end, 10);
    if (*end != '\0') return 0;
    *kind = d[0];
    *size = (int)s;
    if (*kind == 'f') return s == 2 || s == 4 || s == 8 || s == 16;
    if (*kind == 'i' || *kind == 'u') return s == 1 || s == 2 || s == 4 || s == 8;
    if (*kind == 'b') return s == 1;
    return s == 8 || s == 16; /* complex */
}

/* IEEE half precision to double. */
static double sq_half(unsigned int h) {
    int e = (int)((h >> 10) & 0x1f);
    double m = (double)(h & 0x3ff), v;
    if (e == 0) v = ldexp(m, -24);
    else if (e == 31) v = m == 0 ? HUGE_VAL : NAN;
    else v = ldexp(m + 1024.0, e - 25);
    return (h & 0x8000) ? -v : v;
}

static int sq_parse_npy(const unsigned char *data, size_t n, const sq_params *p, double **out, const char *name,
                        char *msg) {
    size_t hlen, off, count = 1, k, need;
    sq_lex x;
    char key[64], descr[64];
    int have_descr = 0, have_order = 0, have_shape = 0, fortran = 0, size = 0, big = 0, ndim = 0, kinds, i;
    long long shape[SQ_MAX_DIMS];
    char kind = 'x';
    double *v;
    const char *why = "the header is not a Python dict of 'descr', 'fortran_order' and 'shape'";
    if (n < 8) {
        why = "EOF: reading magic string";
        goto bad;
    }
    if (!((data[6] == 1 || data[6] == 2 || data[6] == 3) && data[7] == 0)) {
        why = "we only support format version (1,0), (2,0), and (3,0)";
        goto bad;
    }
    if (data[6] == 1) {
        if (n < 10) goto eof_header;
        hlen = (size_t)data[8] | ((size_t)data[9] << 8);
        off = 10;
    } else {
        if (n < 12) goto eof_header;
        hlen = (size_t)data[8] | ((size_t)data[9] << 8) | ((size_t)data[10] << 16) | ((size_t)data[11] << 24);
        off = 12;
    }
    if (hlen > n - off) goto eof_header;
    if (data[6] == 3 && !sq_utf8_valid(data + off, hlen)) {
        why = "the header is not UTF-8";
        goto bad;
    }
    if (hlen > 10000) {
        why = "Header info length is large and may not be safe to load securely";
        goto bad;
    }
    x.p = data + off;
    x.n = hlen;
    x.k = 0;
    if (!sq_lex_char(&x, '{')) goto bad;
    while (!sq_lex_char(&x, '}')) {
        if (!sq_lex_string(&x, key, sizeof key) || !sq_lex_char(&x, ':')) goto bad;
        if (strcmp(key, "descr") == 0) {
            if (!sq_lex_string(&x, descr, sizeof descr)) goto bad;
            have_descr = 1;
        } else if (strcmp(key, "fortran_order") == 0) {
            if (sq_lex_word(&x, "True")) fortran = 1;
            else if (sq_lex_word(&x, "False")) fortran = 0;
            else goto bad;
            have_order = 1;
        } else if (strcmp(key, "shape") == 0) {
            if (!sq_lex_char(&x, '(')) goto bad;
            ndim = 0;
            if (!sq_lex_char(&x, ')')) {
                int comma = 0;
                for (;;) {
                    if (ndim == SQ_MAX_DIMS || !sq_lex_int(&x, &shape[ndim])) goto bad;
                    ndim++;
                    comma = sq_lex_char(&x, ',');
                    if (sq_lex_char(&x, ')')) break;
                    if (!comma) goto bad;
                }
                if (ndim == 1 && !comma) goto bad; /* (5) is an int, not a tuple */
            }
            have_shape = 1;
        } else {
            goto bad;
        }
        if (!sq_lex_char(&x, ',')) {
            if (!sq_lex_char(&x, '}')) goto bad;
            break;
        }
    }
    sq_lex_space(&x);
    if (x.k != x.n || !have_descr || !have_order || !have_shape) goto bad;
    kinds = sq_descr(descr, &kind, &size, &big);
    if (kinds == 2) {
        why = "Object arrays cannot be loaded when allow_pickle=False";
        goto bad;
    }
    if (kinds == 0) {
        why = "descr is not a valid dtype descriptor";
        goto bad;
    }
    off += hlen;
    for (i = 0; i < ndim; i++) {
        if (shape[i] < 0) {
            why = "negative dimensions are not allowed";
            goto bad;
        }
        if (shape[i] != 0 && count > (size_t)-1 / (size_t)shape[i]) {
            why = "the array is larger than memory";
            goto bad;
        }
        count *= (size_t)shape[i];
    }
    if (count > (size_t)-1 / (size_t)size) {
        why = "the array is larger than memory";
        goto bad;
    }
    need = count * (size_t)size;
    if (need > n - off) {
        snprintf(msg, SQ_MSG, "%s: not a readable .npy array (EOF: reading array data, expected %zu bytes got %zu)",
                 name, need, n - off);
        return SQ_EFIELD;
    }
    if (kind == 'b' || kind == 'c') { /* validate_field: numbers only */
        snprintf(msg, SQ_MSG, "field values must be numbers (Pa), got dtype %s",
                 kind == 'b' ? "bool" : size == 8 ? "complex64" : "complex128");
        return SQ_EFIELD;
    }
    if (kind == 'f' && size == 16 && !(sizeof(long double) == 16 && LDBL_MANT_DIG == 64)) {
        why = "float128 is not an x87 extended double on this platform";
        goto bad;
    }
    if (sq_check_shape(shape, ndim, p, msg) != SQ_OK) return SQ_EFIELD;
    v = (double *)malloc((count ? count : 1) * sizeof(double));
    if (v == NULL) {
        snprintf(msg, SQ_MSG, "out of memory reading %s", name);
        return SQ_ENOMEM;
    }
    for (k = 0; k < count; k++) {
        const unsigned char *b = data + off + k * (size_t)size;
        unsigned char le[16];
        int byte;
        double value;
        size_t dest = fortran ? (k % (size_t)p->nz) * (size_t)p->nx + k / (size_t)p->nz : k;
        for (byte = 0; byte < size; byte++) le[byte] = big ? b[size - 1 - byte] : b[byte];
        if (kind == 'f' && size == 8) {
            memcpy(&value, le, 8);
        } else if (kind == 'f' && size == 4) {
            float f;
            memcpy(&f, le, 4);
            value = f;
        } else if (kind == 'f' && size == 2) {
            value = sq_half((unsigned int)le[0] | ((unsigned int)le[1] << 8));
        } else if (kind == 'f') {
            long double q;
            memset(&q, 0, sizeof q);
            memcpy(&q, le, 10); /* x87 extended: 64-bit mantissa, 15-bit exponent, then padding */
            value = (double)q;
        } else {
            unsigned long long bits = 0;
            for (byte = size - 1; byte >= 0; byte--) bits = (bits << 8) | le[byte];
            if (kind == 'u') {
                value = (double)bits;
            } else {
                long long q = size == 8   ? (long long)bits
                              : size == 4 ? (long long)(int)(unsigned int)bits
                              : size == 2 ? (long long)(short)(unsigned short)bits
                                          : (long long)(signed char)(unsigned char)bits;
                value = (double)q;
            }
        }
        v[dest] = value;
    }
    *out = v;
    return SQ_OK;
eof_header:
    why = "EOF: reading array header";
bad:
    snprintf(msg, SQ_MSG, "%s: not a readable .npy array (%s)", name, why);
    return SQ_EFIELD;
}

/* parse_field of the core: the bytes of a .npy file or a CSV text, then validate_field's value checks. */
int sq_parse_field(const unsigned char *data, size_t size, const sq_params *p, double **out, const char *name,
                   char *msg) {
    int rc;
    *out = NULL;
    if (size >= 6 && memcmp(data, "\x93NUMPY", 6) == 0)
        rc = sq_parse_npy(data, size, p, out, name, msg);
    else
        rc = sq_parse_csv(data, size, p, out, name, msg);
    if (rc == SQ_OK) {
        rc = sq_check_field(*out, p->nz, p->nx, msg);
        if (rc != SQ_OK) {
            free(*out);
            *out = NULL;
        }
    }
    return rc;
}

int sq_read_field_file(const char *path, const sq_params *p, double **out, char *msg) {
    char name[SQ_MSG / 2];
    FILE *f;
    struct stat info;
    unsigned char *data;
    size_t size;
    int rc;
    snprintf(name, sizeof name, "field file '%.200s'", path);
    if (stat(path, &info) != 0 || !S_ISREG(info.st_mode)) { /* a directory opens on Linux: not a file */
        snprintf(msg, SQ_MSG, "field file '%.400s' does not exist or is not a file", path);
        return SQ_EFIELD;
    }
    f = fopen(path, "rb");
    if (f == NULL) {
        snprintf(msg, SQ_MSG, "field file '%.400s' cannot be read: %s", path, strerror(errno));
        return SQ_EFIELD;
    }
    size = (size_t)info.st_size;
    data = (unsigned char *)malloc(size + 1);
    if (data == NULL) {
        fclose(f);
        snprintf(msg, SQ_MSG, "out of memory reading %s", name);
        return SQ_ENOMEM;
    }
    if (fread(data, 1, size, f) != size) {
        snprintf(msg, SQ_MSG, "field file '%.400s' cannot be read: %s", path,
                 ferror(f) ? strerror(errno) : "shorter than its size");
        fclose(f);
        free(data);
        return SQ_EFIELD;
    }
    fclose(f);
    data[size] = '\0';
    rc = sq_parse_field(data, size, p, out, name, msg);
    free(data);
    return rc;
}
