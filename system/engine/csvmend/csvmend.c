/* orjson's JSON of rows of floats -> the CSV text repr gives (system/engine/csvtext.py).
 *
 * orjson writes each float with the shortest round-trip digits, the digits repr writes; the
 * layout differs from repr's in two places only (tested against repr, tests/test_tool.py):
 *   a one-digit exponent, "1e-7", where repr writes two, "1e-07";
 *   1e-5 <= |x| < 1e-4 positional, "0.000015", where repr writes "1.5e-05".
 * This pass mends both, turns "[[a,b],[c,d]]" into "a,b\nc,d\n", and returns the bytes written;
 * 0 for text that is not such a block, or has a value that is not a number (orjson's null for
 * NaN and inf, true, false, strings): the caller then formats by repr. A rule of our own.
 *
 *   size_t qc_mend(const char *in, size_t n, char *out, size_t cap);
 *
 * Every value grows by at most one byte and takes at least two with its separator, so
 * cap >= n + n / 2 + 2 always suffices.
 */
#include <stddef.h>
#include <string.h>

static int is_digit(char c) { return c >= '0' && c <= '9'; }

size_t qc_mend(const char *in, size_t n, char *out, size_t cap) {
  if (n < 4 || in[0] != '[' || in[1] != '[' || in[n - 1] != ']' || in[n - 2] != ']') return 0;
  if (cap < n + n / 2 + 2) return 0;
  const char *p = in + 2, *end = in + n - 2;   /* between the outer "[[" and "]]" */
  char *o = out;
  while (p < end) {
    const char *t = p;                          /* one value: up to ',' or ']' */
    while (p < end && *p != ',' && *p != ']') {
      char ch = *p++;                           /* null (NaN, inf), true, a string: not a float */
      if (!is_digit(ch) && ch != '.' && ch != '-' && ch != '+' && ch != 'e') return 0;
    }
    if (p == t) return 0;
    const char *v = t;
    if (*v == '-') *o++ = *v++;
    if (p - v > 7 && memcmp(v, "0.0000", 6) == 0 && v[6] >= '1' && v[6] <= '9') {
      *o++ = v[6];                              /* 0.0000dddd -> d.ddde-05 */
      if (p - v > 7) {
        *o++ = '.';
        memcpy(o, v + 7, (size_t) (p - v - 7));
        o += p - v - 7;
      }
      memcpy(o, "e-05", 4);
      o += 4;
    } else if (p - v == 7 && memcmp(v, "0.0000", 6) == 0 && v[6] >= '1' && v[6] <= '9') {
      *o++ = v[6];                              /* 0.0000d -> de-05 */
      memcpy(o, "e-05", 4);
      o += 4;
    } else {
      const char *e = memchr(v, 'e', (size_t) (p - v));
      if (e != NULL && p - e == 3 && (e[1] == '-' || e[1] == '+') && is_digit(e[2])) {
        memcpy(o, v, (size_t) (e - v + 2));     /* 1e-7 -> 1e-07 */
        o += e - v + 2;
        *o++ = '0';
        *o++ = e[2];
      } else {
        memcpy(o, v, (size_t) (p - v));
        o += p - v;
      }
    }
    if (p == end) break;
    if (*p == ',') { *o++ = ','; ++p; continue; }
    /* "],[" between rows */
    if (end - p < 3 || p[1] != ',' || p[2] != '[') return 0;
    *o++ = '\n';
    p += 3;
  }
  *o++ = '\n';
  return (size_t) (o - out);
}
