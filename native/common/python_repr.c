/*
 * python_repr: a double as CPython's repr(float) writes it (float_repr_style 'short': the
 * shortest digits that read back as the number), so that the C cores' messages read as their
 * Python twins'. Plain C99, no FMI; shared by the plant and controller cores.
 */

#include "python_repr.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* whether the digits d1 d2 ... dn with x = 0.d1d2...dn * 10^decpt read back as x (written
 * as the integer d1d2...dn * 10^(decpt - n): no decimal point, whatever the C locale) */
static int reads_back(const char *digits, int decpt, double x)
{
    char text[48];
    snprintf(text, sizeof text, "%se%d", digits, decpt - (int)strlen(digits));
    return strtod(text, NULL) == x;
}

/* digits +-1 in the last place (n digits, carry and borrow), decpt adjusted */
static void next_digits(char *digits, int n, int *decpt, int up)
{
    int i = n - 1;
    if (up) {
        while (i >= 0 && digits[i] == '9') digits[i--] = '0';
        if (i >= 0) {
            ++digits[i];
        } else { /* 99..9 + 1 = 100..0 */
            digits[0] = '1';
            ++*decpt;
        }
    } else {
        while (i >= 0 && digits[i] == '0') digits[i--] = '9';
        --digits[i]; /* digits[0] >= 1: x > 0 */
        if (digits[0] == '0') { /* 100..0 - 1 = 099..9: one place less */
            memmove(digits, digits + 1, (size_t)(n - 1));
            digits[n - 1] = '9';
            --*decpt;
        }
    }
}

/* the shortest digits that read back as x > 0 (as repr: David Gay's shortest round trip) and
 * the decimal point's position, x = 0.d1d2d3... * 10^decpt: at each length the correctly
 * rounded digits, else the neighbour on the other side of x (at a power of two the rounding
 * interval is wider above x than below) */
static int shortest_digits(double x, char digits[24], int *decpt)
{
    char text[40];
    const char *c;
    int precision, n = 0;
    for (precision = 1; precision <= 17; ++precision) {
        snprintf(text, sizeof text, "%.*e", precision - 1, x);
        for (n = 0, c = text; *c != '\0' && *c != 'e'; ++c)
            if (*c >= '0' && *c <= '9') digits[n++] = *c;
        digits[n] = '\0';
        *decpt = atoi(c + 1) + 1;
        if (reads_back(digits, *decpt, x)) break;
        next_digits(digits, n, decpt, strtod(text, NULL) < x);
        if (reads_back(digits, *decpt, x)) break;
    }
    while (n > 1 && digits[n - 1] == '0') digits[--n] = '\0';
    return n;
}

/* repr(float) of CPython (float_repr_style 'short'): exponent form iff decpt <= -4 or > 16 */
char *python_repr(double x, char text[PYTHON_REPR_SIZE])
{
    char digits[24];
    int decpt, n, i;
    char *out = text;
    if (isnan(x)) return strcpy(text, "nan");
    if (isinf(x)) return strcpy(text, x < 0 ? "-inf" : "inf");
    if (signbit(x)) *out++ = '-';
    if (x == 0.0) {
        strcpy(out, "0.0");
        return text;
    }
    n = shortest_digits(fabs(x), digits, &decpt);
    if (decpt <= -4 || decpt > 16) {
        *out++ = digits[0];
        if (n > 1) {
            *out++ = '.';
            for (i = 1; i < n; ++i) *out++ = digits[i];
        }
        sprintf(out, "e%+.02d", decpt - 1);
    } else if (decpt <= 0) {
        *out++ = '0';
        *out++ = '.';
        for (i = 0; i < -decpt; ++i) *out++ = '0';
        strcpy(out, digits);
    } else if (decpt >= n) {
        strcpy(out, digits);
        out += n;
        for (i = n; i < decpt; ++i) *out++ = '0';
        strcpy(out, ".0");
    } else {
        memcpy(out, digits, (size_t)decpt);
        out += decpt;
        *out++ = '.';
        strcpy(out, digits + decpt);
    }
    return text;
}
