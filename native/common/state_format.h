/*
 * state_format.h: the serialized FMU state of fmus/_fmi/state_format.py in C (its docstring is
 * the specification; format version 1, little-endian):
 *
 *     magic (8 bytes) | version u32 | total length u32 | model identifier (u16 + UTF-8) |
 *     GUID (u16 + UTF-8) | field count u32 | fields (u16 name, u8 kind, u32 count, data) | CRC-32
 *
 * Writing: state_begin, one state_put_* per field, state_end; with a NULL buffer nothing is
 * written and state_end returns the size needed. Reading: state_parse checks the whole byte
 * string (magic, version, length, checksum, every length against the bytes that are left,
 * each field's kind and count) and indexes its fields without copying; only numbers and text
 * are ever read from it. Plain C99, no FMI, no allocation.
 */
#ifndef TIMOSHENKO_STATE_FORMAT_H
#define TIMOSHENKO_STATE_FORMAT_H

#include <stddef.h>
#include <stdint.h>

#define STATE_FORMAT_VERSION 1u
/* field kinds, as in state_format.py */
enum { STATE_NONE, STATE_FLOAT, STATE_FLOATS, STATE_INTEGER, STATE_BOOLEAN, STATE_TEXT };

typedef struct {
    unsigned char *buffer; /* NULL: only count the bytes */
    size_t position;
} StateWriter;

void state_begin(StateWriter *w, const char *model_identifier, const char *guid, uint32_t n_fields);
void state_put_float(StateWriter *w, const char *name, double value);
void state_put_floats(StateWriter *w, const char *name, const double *values, size_t count);
/* a FLOATS field written value by value: the head, then `count` state_put_real */
void state_put_floats_head(StateWriter *w, const char *name, size_t count);
void state_put_real(StateWriter *w, double value);
void state_put_integer(StateWriter *w, const char *name, int64_t value);
void state_put_boolean(StateWriter *w, const char *name, int value);
/* fills in the total length and appends the CRC-32; returns the state's size in bytes */
size_t state_end(StateWriter *w);

/* one field of a parsed state: its name (not NUL-terminated), kind, count and raw data */
typedef struct {
    const char *name;
    size_t name_length;
    unsigned kind;
    uint32_t count;
    const unsigned char *data;
} StateField;

typedef struct {
    const char *model_identifier, *guid; /* not NUL-terminated */
    size_t model_identifier_length, guid_length;
    StateField *fields;                  /* the caller's array of max_fields */
    uint32_t n_fields;
} StateIndex;

/* parses data[0..size) into index (fields: an array of max_fields); 1 if well formed, else 0
 * with the reason in message (what is wrong and what is allowed) */
int state_parse(const unsigned char *data, size_t size, StateIndex *index, StateField *fields,
                uint32_t max_fields, char *message, size_t message_size);
/* the field named `name`, or NULL */
const StateField *state_find(const StateIndex *index, const char *name);
/* the k-th float64 of a FLOAT/FLOATS field, the i64 of an INTEGER, the byte of a BOOLEAN */
double state_float(const StateField *field, size_t k);
int64_t state_integer(const StateField *field);
int state_boolean(const StateField *field);
/* a counted text of a state as printable ASCII for a message: at most 60 characters, any
 * other byte as '?' (a forged state may hold anything); returns out (of STATE_TEXT_SIZE) */
#define STATE_TEXT_SIZE 64
const char *state_printable(const char *text, size_t length, char out[STATE_TEXT_SIZE]);
/* whether a counted text equals the NUL-terminated `expected` */
int state_text_is(const char *text, size_t length, const char *expected);

#endif
