/* CSV rows of doubles as text, each value exactly Python's repr(float) (a rule of our own: the
 * results.csv format of system/engine/results.py, byte-identical to ",".join(map(repr, row))).
 *
 * The digits are Ryu's shortest round-trip decimal (ryu/, Ulf Adams, Boost Software License 1.0,
 * vendored unchanged from github.com/ulfjack/ryu at e3e090c): the fewest significant digits that
 * read back to the same double and, among those, the nearest (ties to even), which is what
 * CPython's repr takes from David Gay's dtoa in mode 0. The layout is CPython's
 * format_float_short for the 'r' type with Py_DTSF_ADD_DOT_0: positional when the decimal point
 * position decpt (value = 0.d1d2... x 10^decpt) satisfies -4 < decpt <= 16, else d.ddde+XX with
 * at least two exponent digits; "nan", "inf", "-inf"; "-0.0".
 *
 *   size_t qc_format_rows(const double *v, size_t rows, size_t cols, char *out, size_t cap);
 *
 * writes rows lines of cols comma-separated values, each line ended by '\n', and returns the
 * number of bytes written, or 0 when cap is too small (QC_MAX_VALUE_CHARS + 1 bytes per value
 * always suffice).
 */
#include "ryu/d2s.c"

#define QC_MAX_VALUE_CHARS 24   /* "-1.2345678901234567e-308" */

static char *put_value(char *p, const double f) {
  const uint64_t bits = double_to_bits(f);
  const bool sign = (bits >> 63) != 0;
  const uint64_t mant = bits & ((1ull << DOUBLE_MANTISSA_BITS) - 1);
  const uint32_t expo = (uint32_t) ((bits >> DOUBLE_MANTISSA_BITS) & ((1u << DOUBLE_EXPONENT_BITS) - 1));
  if (expo == (1u << DOUBLE_EXPONENT_BITS) - 1u) {
    if (mant != 0) { memcpy(p, "nan", 3); return p + 3; }          /* repr ignores a NaN's sign */
    if (sign) *p++ = '-';
    memcpy(p, "inf", 3);
    return p + 3;
  }
  if (sign) *p++ = '-';
  if (expo == 0 && mant == 0) { memcpy(p, "0.0", 3); return p + 3; }
  floating_decimal_64 v;
  if (d2d_small_int(mant, expo, &v)) {          /* integers below 2^53: exact, strip the zeros */
    for (;;) {
      const uint64_t q = div10(v.mantissa);
      if ((uint32_t) v.mantissa - 10 * (uint32_t) q != 0) break;
      v.mantissa = q;
      ++v.exponent;
    }
  } else {
    v = d2d(mant, expo);
  }
  char digits[17];
  const int n = (int) decimalLength17(v.mantissa);
  uint64_t m = v.mantissa;
  for (int i = n - 1; i >= 0; --i) { digits[i] = (char) ('0' + (int) (m % 10)); m /= 10; }
  const int decpt = n + v.exponent;
  if (decpt > -4 && decpt <= 16) {                          /* positional */
    if (decpt <= 0) {
      *p++ = '0'; *p++ = '.';
      for (int i = 0; i < -decpt; ++i) *p++ = '0';
      memcpy(p, digits, (size_t) n); p += n;
    } else if (decpt >= n) {
      memcpy(p, digits, (size_t) n); p += n;
      for (int i = n; i < decpt; ++i) *p++ = '0';
      *p++ = '.'; *p++ = '0';
    } else {
      memcpy(p, digits, (size_t) decpt); p += decpt;
      *p++ = '.';
      memcpy(p, digits + decpt, (size_t) (n - decpt)); p += n - decpt;
    }
    return p;
  }
  *p++ = digits[0];                                          /* exponential */
  if (n > 1) { *p++ = '.'; memcpy(p, digits + 1, (size_t) (n - 1)); p += n - 1; }
  int e = decpt - 1;
  *p++ = 'e';
  *p++ = e < 0 ? '-' : '+';
  if (e < 0) e = -e;
  if (e >= 100) { *p++ = (char) ('0' + e / 100); e %= 100; *p++ = (char) ('0' + e / 10); }
  else { *p++ = (char) ('0' + e / 10); }
  *p++ = (char) ('0' + e % 10);
  return p;
}

size_t qc_format_rows(const double *v, size_t rows, size_t cols, char *out, size_t cap) {
  if (cols == 0 || cap / (QC_MAX_VALUE_CHARS + 1) / cols < rows) return 0;
  char *p = out;
  for (size_t r = 0; r < rows; ++r) {
    for (size_t c = 0; c < cols; ++c) {
      p = put_value(p, *v++);
      *p++ = ',';
    }
    p[-1] = '\n';
  }
  return (size_t) (p - out);
}
