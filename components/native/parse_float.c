/* Python float() grammar on ASCII text; see parse_float.h. */
#include "parse_float.h"

#include <locale.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PARSE_BUF 512  /* longest number text accepted */

int parse_is_space(char c)
{
    unsigned char u = (unsigned char)c;
    return u == ' ' || (u >= 0x09 && u <= 0x0d) || (u >= 0x1c && u <= 0x1f);
}

static int is_digit(char c) { return c >= '0' && c <= '9'; }

static int lower_equals(const char *s, size_t len, const char *word)
{
    size_t i;
    if (strlen(word) != len)
        return 0;
    for (i = 0; i < len; i++) {
        char c = s[i];
        if (c >= 'A' && c <= 'Z')
            c = (char)(c - 'A' + 'a');
        if (c != word[i])
            return 0;
    }
    return 1;
}

/* digitpart = digit ("_"? digit)*; copies the digits to buf, returns chars read (0: none) */
static size_t digit_part(const char *s, size_t len, char *buf, size_t *nb)
{
    size_t i = 0;
    if (i >= len || !is_digit(s[i]))
        return 0;
    buf[(*nb)++] = s[i++];
    while (i < len) {
        if (is_digit(s[i])) {
            buf[(*nb)++] = s[i++];
        } else if (s[i] == '_' && i + 1 < len && is_digit(s[i + 1])) {
            buf[(*nb)++] = s[i + 1];
            i += 2;
        } else {
            break;
        }
    }
    return i;
}

int parse_python_float(const char *text, size_t len, double *out)
{
    char buf[PARSE_BUF + 16];
    size_t nb = 0, i = 0, k, mant_digits = 0;
    char *end;
    const char *point;
    while (len > 0 && parse_is_space(text[0])) {
        text++;
        len--;
    }
    while (len > 0 && parse_is_space(text[len - 1]))
        len--;
    if (len == 0 || len >= PARSE_BUF)  /* longer texts: rejected (Python has no limit) */
        return 1;
    if (text[0] == '+' || text[0] == '-')
        buf[nb++] = text[i++];
    if (lower_equals(text + i, len - i, "inf") || lower_equals(text + i, len - i, "infinity")
        || lower_equals(text + i, len - i, "nan")) {
        double x = lower_equals(text + i, len - i, "nan") ? (double)NAN : HUGE_VAL;
        *out = (text[0] == '-') ? -x : x;
        return 0;
    }
    k = digit_part(text + i, len - i, buf, &nb);
    mant_digits += k;
    i += k;
    if (i < len && text[i] == '.') {
        /* the C library reads the locale's decimal point */
        point = localeconv()->decimal_point;
        while (*point)
            buf[nb++] = *point++;
        i++;
        k = digit_part(text + i, len - i, buf, &nb);
        mant_digits += k;
        i += k;
    }
    if (mant_digits == 0)
        return 1;
    if (i < len && (text[i] == 'e' || text[i] == 'E')) {
        buf[nb++] = 'e';
        i++;
        if (i < len && (text[i] == '+' || text[i] == '-'))
            buf[nb++] = text[i++];
        k = digit_part(text + i, len - i, buf, &nb);
        if (k == 0)
            return 1;
        i += k;
    }
    if (i != len)
        return 1;
    buf[nb] = '\0';
    *out = strtod(buf, &end);
    return *end != '\0';
}
