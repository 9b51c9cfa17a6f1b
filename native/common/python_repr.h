/* python_repr: a double as CPython's repr(float) writes it (python_repr.c). Plain C99. */
#ifndef PYTHON_REPR_H
#define PYTHON_REPR_H

/* room for any repr: sign, 17 digits, point, exponent and the terminating zero */
#define PYTHON_REPR_SIZE 32

/* x as repr(x) (nan, inf, -inf, -0.0 included) into text; returns text */
char *python_repr(double x, char text[PYTHON_REPR_SIZE]);

#endif
