/* state_format.c: the serialized FMU state of fmus/_fmi/state_format.py (see state_format.h) */
#include "state_format.h"

#include <stdio.h>
#include <string.h>

static const unsigned char MAGIC[8] = {0x89, 'T', 'C', 'S', '\r', '\n', 0x1a, '\n'};
#define PREAMBLE 16 /* magic, version, total length */
#define CRC_SIZE 4

/* zlib's CRC-32 (as in zip and PNG), bitwise: states are small */
static uint32_t crc32_of(const unsigned char *data, size_t size)
{
    uint32_t crc = 0xFFFFFFFFu;
    size_t k;
    int bit;
    for (k = 0; k < size; ++k) {
        crc ^= data[k];
        for (bit = 0; bit < 8; ++bit) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

/* ------------------------------------------------------------------ writing */
static void put_uint(StateWriter *w, uint64_t value, int bytes)
{
    int k;
    for (k = 0; k < bytes; ++k, ++w->position)
        if (w->buffer) w->buffer[w->position] = (unsigned char)(value >> (8 * k));
}

static void put_bytes(StateWriter *w, const void *data, size_t size)
{
    if (w->buffer) memcpy(w->buffer + w->position, data, size);
    w->position += size;
}

static void put_text16(StateWriter *w, const char *text)
{
    put_uint(w, strlen(text), 2);
    put_bytes(w, text, strlen(text));
}

void state_put_real(StateWriter *w, double value)
{
    uint64_t bits;
    memcpy(&bits, &value, sizeof bits);
    put_uint(w, bits, 8);
}

static void put_head(StateWriter *w, const char *name, unsigned kind, size_t count)
{
    put_text16(w, name);
    put_uint(w, kind, 1);
    put_uint(w, count, 4);
}

void state_begin(StateWriter *w, const char *model_identifier, const char *guid, uint32_t n_fields)
{
    w->position = 0;
    put_bytes(w, MAGIC, sizeof MAGIC);
    put_uint(w, STATE_FORMAT_VERSION, 4);
    put_uint(w, 0, 4); /* the total length: state_end fills it in */
    put_text16(w, model_identifier);
    put_text16(w, guid);
    put_uint(w, n_fields, 4);
}

void state_put_float(StateWriter *w, const char *name, double value)
{
    put_head(w, name, STATE_FLOAT, 1);
    state_put_real(w, value);
}

void state_put_floats(StateWriter *w, const char *name, const double *values, size_t count)
{
    size_t k;
    state_put_floats_head(w, name, count);
    for (k = 0; k < count; ++k) state_put_real(w, values[k]);
}

void state_put_floats_head(StateWriter *w, const char *name, size_t count)
{
    put_head(w, name, STATE_FLOATS, count);
}

void state_put_integer(StateWriter *w, const char *name, int64_t value)
{
    put_head(w, name, STATE_INTEGER, 1);
    put_uint(w, (uint64_t)value, 8);
}

void state_put_boolean(StateWriter *w, const char *name, int value)
{
    put_head(w, name, STATE_BOOLEAN, 1);
    put_uint(w, value ? 1 : 0, 1);
}

size_t state_end(StateWriter *w)
{
    if (w->buffer) {
        StateWriter total = {w->buffer, 12};
        put_uint(&total, w->position + CRC_SIZE, 4);
        put_uint(w, crc32_of(w->buffer, w->position), 4);
    } else {
        w->position += CRC_SIZE;
    }
    return w->position;
}

/* ------------------------------------------------------------------ reading */
typedef struct {
    const unsigned char *data;
    size_t position, end;
} Reader;

/* the next `size` bytes, or NULL (nothing taken) when fewer are left */
static const unsigned char *take(Reader *r, size_t size)
{
    const unsigned char *p;
    if (size > r->end - r->position) return NULL;
    p = r->data + r->position;
    r->position += size;
    return p;
}

static uint64_t le(const unsigned char *p, int bytes)
{
    uint64_t value = 0;
    int k;
    for (k = 0; k < bytes; ++k) value |= (uint64_t)p[k] << (8 * k);
    return value;
}

static int get_uint(Reader *r, int bytes, uint64_t *value)
{
    const unsigned char *p = take(r, (size_t)bytes);
    if (p == NULL) return 0;
    *value = le(p, bytes);
    return 1;
}

static int get_text16(Reader *r, const char **text, size_t *length)
{
    uint64_t n;
    if (!get_uint(r, 2, &n) || (*text = (const char *)take(r, (size_t)n)) == NULL) return 0;
    *length = (size_t)n;
    return 1;
}

const char *state_printable(const char *text, size_t length, char out[STATE_TEXT_SIZE])
{
    size_t k, n = length < STATE_TEXT_SIZE - 4 ? length : STATE_TEXT_SIZE - 4;
    for (k = 0; k < n; ++k) out[k] = text[k] >= 0x20 && text[k] < 0x7f ? text[k] : '?';
    if (n < length) out[n++] = '.', out[n++] = '.', out[n++] = '.';
    out[n] = '\0';
    return out;
}

int state_text_is(const char *text, size_t length, const char *expected)
{
    return length == strlen(expected) && memcmp(text, expected, length) == 0;
}

/* the data size of a field of `kind` with `count`, or 0 with *ok = 0 when the pair is not
 * allowed (none count 0; float, integer, boolean count 1; floats and text any count) */
static size_t data_size(unsigned kind, uint64_t count, int *ok)
{
    static const uint64_t fixed_count[] = {0, 1, 0, 1, 1, 0};
    static const size_t item_size[] = {0, 8, 8, 8, 1, 1};
    *ok = kind <= STATE_TEXT && (kind == STATE_FLOATS || kind == STATE_TEXT ||
                                 count == fixed_count[kind]);
    if (!*ok || count > SIZE_MAX / 8) return 0;
    return (size_t)count * item_size[kind];
}

#define FAIL(...) do { snprintf(message, message_size, __VA_ARGS__); return 0; } while (0)

static int parse_field(Reader *r, StateField *field, uint32_t index, char *message, size_t message_size)
{
    char name[STATE_TEXT_SIZE];
    uint64_t kind = 0, count = 0;
    size_t size;
    int ok;
    if (!get_text16(r, &field->name, &field->name_length) || !get_uint(r, 1, &kind) ||
        !get_uint(r, 4, &count))
        FAIL("field %u is truncated", (unsigned)index);
    state_printable(field->name, field->name_length, name);
    size = data_size((unsigned)kind, count, &ok);
    if (!ok)
        FAIL("field %s: kind %u with count %llu; allowed: 0 none, 1 float, 2 floats, 3 integer, "
             "4 boolean, 5 text (none count 0; float, integer, boolean count 1)", name,
             (unsigned)kind, (unsigned long long)count);
    if ((field->data = take(r, size)) == NULL)
        FAIL("field %s needs %zu bytes, only %zu are left", name, size, r->end - r->position);
    if (kind == STATE_BOOLEAN && field->data[0] > 1)
        FAIL("field %s: boolean byte %u; allowed: 0 or 1", name, (unsigned)field->data[0]);
    field->kind = (unsigned)kind;
    field->count = (uint32_t)count;
    return 1;
}

static int check_preamble(const unsigned char *data, size_t size, char *message, size_t message_size)
{
    uint64_t version, total;
    if (size < PREAMBLE + CRC_SIZE || memcmp(data, MAGIC, sizeof MAGIC) != 0)
        FAIL("%zu bytes that do not start with the serialized-state magic "
             "(89 54 43 53 0d 0a 1a 0a): not an FMU state of timoshenko-cosim", size);
    version = le(data + 8, 4);
    total = le(data + 12, 4);
    if (version != STATE_FORMAT_VERSION)
        FAIL("format version %llu: this FMU reads version %u only", (unsigned long long)version,
             STATE_FORMAT_VERSION);
    if (total != size)
        FAIL("%zu bytes where the header declares %llu: truncated or padded", size,
             (unsigned long long)total);
    if (crc32_of(data, size - CRC_SIZE) != (uint32_t)le(data + size - CRC_SIZE, 4))
        FAIL("the CRC-32 checksum does not match: the state is damaged");
    return 1;
}

int state_parse(const unsigned char *data, size_t size, StateIndex *index, StateField *fields,
                uint32_t max_fields, char *message, size_t message_size)
{
    Reader r;
    char name[STATE_TEXT_SIZE];
    uint64_t count = 0;
    uint32_t f, g;
    if (!check_preamble(data, size, message, message_size)) return 0;
    r.data = data;
    r.position = PREAMBLE;
    r.end = size - CRC_SIZE;
    if (!get_text16(&r, &index->model_identifier, &index->model_identifier_length) ||
        !get_text16(&r, &index->guid, &index->guid_length) || !get_uint(&r, 4, &count))
        FAIL("the model identifier, GUID or field count is truncated");
    if (count > max_fields)
        FAIL("the state has %llu fields: this FMU's states have at most %u",
             (unsigned long long)count, (unsigned)max_fields);
    index->fields = fields;
    index->n_fields = (uint32_t)count;
    for (f = 0; f < index->n_fields; ++f) {
        if (!parse_field(&r, &fields[f], f, message, message_size)) return 0;
        for (g = 0; g < f; ++g)
            if (fields[g].name_length == fields[f].name_length &&
                memcmp(fields[g].name, fields[f].name, fields[f].name_length) == 0)
                FAIL("field %s appears twice", state_printable(fields[f].name, fields[f].name_length, name));
    }
    if (r.position != r.end)
        FAIL("%zu bytes after the last of %u fields", r.end - r.position, (unsigned)index->n_fields);
    return 1;
}

const StateField *state_find(const StateIndex *index, const char *name)
{
    uint32_t f;
    for (f = 0; f < index->n_fields; ++f)
        if (state_text_is(index->fields[f].name, index->fields[f].name_length, name))
            return &index->fields[f];
    return NULL;
}

double state_float(const StateField *field, size_t k)
{
    uint64_t bits = le(field->data + 8 * k, 8);
    double value;
    memcpy(&value, &bits, sizeof value);
    return value;
}

int64_t state_integer(const StateField *field)
{
    return (int64_t)le(field->data, 8);
}

int state_boolean(const StateField *field)
{
    return field->data[0] ? 1 : 0;
}
