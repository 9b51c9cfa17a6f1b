/*
 * host.c: a minimal FMI 2.0 co-simulation host with no Python and no XML parsing, for the
 * tests (tests/support/native_host.py writes its plans from the model descriptions and compiles it).
 *
 *     host PLAN        exit 0 if every call returned what the plan expects, 1 if not, 2 on a
 *                      plan it cannot read
 *
 * A plan is one call per line ('#' starts a comment), optionally ending in `-> STATUS` (ok,
 * warning, discard, error, fatal, null for a load whose fmi2Instantiate must fail, or any for
 * ok or error - what a forged state may get; ok when absent). SLOT names an instance; VR a value reference:
 *
 *     load SLOT LIBRARY GUID NAME     dlopen the binary (LoadLibrary on Windows: the host
 *                                     cross-compiles with mingw-w64), fmi2Instantiate
 *                                     (co-simulation)
 *     setup SLOT T0 | enter SLOT | exit SLOT | terminate SLOT | reset SLOT | free SLOT
 *     set_real SLOT VR X [VR X ...]   (X: a number, nan, inf, -inf)
 *     set_integer SLOT VR N [...] | set_boolean SLOT VR 0|1 [...]
 *     get_real SLOT VR [VR ...]       prints "get_real SLOT x ..." (%.17g)
 *     get_integer SLOT VR [...] | get_boolean SLOT VR [...]
 *     step SLOT T H                   fmi2DoStep
 *     save SLOT                       fmi2GetFMUstate + fmi2SerializeFMUstate into SLOT's buffer
 *     restore SLOT [FROM]             fmi2DeSerializeFMUstate of the buffer (FROM's: another
 *                                     instance's state) + fmi2SetFMUstate
 *     damage SLOT OFFSET MASK         buffer[OFFSET] ^= MASK (OFFSET < 0: from the end)
 *     truncate SLOT SIZE              the buffer's first SIZE bytes only
 *     write SLOT PATH | read SLOT PATH  the buffer to / from a file (a state another program
 *                                     decodes or wrote)
 *     reseal SLOT                     the buffer's total length (bytes 12..15) and CRC-32 (its
 *                                     last 4 bytes) made to fit again, as a forger would
 *     wire SLOT VR SLOT VR            a connection (Real) for loop
 *     record SLOT VR [VR ...]         values that loop prints after every step
 *     loop T0 H N                     N Gauss-Seidel steps: the slots in load order, each one's
 *                                     wired inputs set from its sources, then fmi2DoStep;
 *                                     prints "record T x ..." after each step
 *
 * Log messages of the FMUs go to stderr as "log NAME STATUS: MESSAGE".
 */
#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN /* no winsock: its connect() is not ours */
#include <windows.h>
#else
#include <dlfcn.h>
#endif
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_SLOTS 8
#define MAX_WIRES 64
#define MAX_RECORDS 512
#define MAX_TOKENS 520
#define LINE_SIZE 8192

typedef struct {
    char name[32];
    void *library;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2GetIntegerTYPE *get_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2GetBooleanTYPE *get_boolean;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *state_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
    unsigned char *buffer;
    size_t buffer_size;
} Slot;

typedef struct { int from, to; fmi2ValueReference from_vr, to_vr; } Wire;
typedef struct { int slot; fmi2ValueReference vr; } Record;

typedef struct {
    Slot slot[MAX_SLOTS];
    int n_slots;
    Wire wire[MAX_WIRES];
    int n_wires;
    Record record[MAX_RECORDS];
    int n_records;
    int mismatches;
} Host;

static const char *const STATUS_NAME[] = {"ok", "warning", "discard", "error", "fatal", "pending"};

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env; (void)category;
    fprintf(stderr, "log %s %s: ", name ? name : "?", status <= fmi2Pending ? STATUS_NAME[status] : "?");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static int find_slot(Host *h, const char *name)
{
    int i;
    for (i = 0; i < h->n_slots; ++i)
        if (strcmp(h->slot[i].name, name) == 0) return i;
    return -1;
}

/* the library's function `name`, or NULL (reported) */
static void *function(Slot *s, const char *name)
{
#ifdef _WIN32
    void *f = (void *)GetProcAddress((HMODULE)s->library, name);
#else
    void *f = dlsym(s->library, name);
#endif
    if (f == NULL) fprintf(stderr, "host: %s does not export %s\n", s->name, name);
    return f;
}

/* dlopen (LoadLibrary on Windows) + every function the plans use; 0 when missing */
static int open_library(Slot *s, const char *path)
{
#ifdef _WIN32
    s->library = (void *)LoadLibraryA(path);
    if (s->library == NULL) {
        fprintf(stderr, "host: LoadLibrary %s: error %lu\n", path, (unsigned long)GetLastError());
        return 0;
    }
#else
    s->library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (s->library == NULL) {
        fprintf(stderr, "host: dlopen %s: %s\n", path, dlerror());
        return 0;
    }
#endif
#define BIND(field, name) if ((*(void **)&s->field = function(s, name)) == NULL) return 0
    BIND(instantiate, "fmi2Instantiate"); BIND(free_instance, "fmi2FreeInstance");
    BIND(setup, "fmi2SetupExperiment"); BIND(enter, "fmi2EnterInitializationMode");
    BIND(exit_init, "fmi2ExitInitializationMode"); BIND(terminate, "fmi2Terminate");
    BIND(reset, "fmi2Reset"); BIND(set_real, "fmi2SetReal"); BIND(get_real, "fmi2GetReal");
    BIND(set_integer, "fmi2SetInteger"); BIND(get_integer, "fmi2GetInteger");
    BIND(set_boolean, "fmi2SetBoolean"); BIND(get_boolean, "fmi2GetBoolean");
    BIND(do_step, "fmi2DoStep"); BIND(get_state, "fmi2GetFMUstate");
    BIND(set_state, "fmi2SetFMUstate"); BIND(free_state, "fmi2FreeFMUstate");
    BIND(state_size, "fmi2SerializedFMUstateSize"); BIND(serialize, "fmi2SerializeFMUstate");
    BIND(deserialize, "fmi2DeSerializeFMUstate");
#undef BIND
    return 1;
}

/* ------------------------------------------------------------------ the calls */
static int load(Host *h, char **tok, int n)
{
    Slot *s;
    if (n != 5 || h->n_slots == MAX_SLOTS || find_slot(h, tok[1]) >= 0) return -2;
    s = &h->slot[h->n_slots];
    memset(s, 0, sizeof *s);
    snprintf(s->name, sizeof s->name, "%s", tok[1]);
    if (!open_library(s, tok[2])) return -2;
    s->c = s->instantiate(tok[4], fmi2CoSimulation, tok[3], "", &CALLBACKS, fmi2False, fmi2True);
    if (s->c == NULL) return -1; /* "null"; the slot is not kept */
    h->n_slots++;
    return fmi2OK;
}

static int save(Slot *s)
{
    fmi2FMUstate state = NULL;
    size_t size = 0;
    int status = s->get_state(s->c, &state);
    if (status == fmi2OK) status = s->state_size(s->c, state, &size);
    if (status == fmi2OK) {
        free(s->buffer);
        s->buffer = (unsigned char *)malloc(size);
        s->buffer_size = size;
        status = s->buffer ? s->serialize(s->c, state, (fmi2Byte *)s->buffer, size) : fmi2Fatal;
    }
    if (state != NULL) s->free_state(s->c, &state);
    return status;
}

static int restore(Slot *s, const Slot *from)
{
    fmi2FMUstate state = NULL;
    int status = s->deserialize(s->c, (const fmi2Byte *)from->buffer, from->buffer_size, &state);
    if (status == fmi2OK) status = s->set_state(s->c, state);
    if (state != NULL) s->free_state(s->c, &state);
    return status;
}

/* the slot's buffer written to, or read from, the file `path` */
static int file_buffer(Slot *s, const char *path, int write)
{
    FILE *file = fopen(path, write ? "wb" : "rb");
    long size;
    int ok;
    if (file == NULL) return -2;
    if (write) {
        ok = fwrite(s->buffer, 1, s->buffer_size, file) == s->buffer_size;
    } else {
        ok = fseek(file, 0, SEEK_END) == 0 && (size = ftell(file)) >= 0 && fseek(file, 0, SEEK_SET) == 0;
        if (ok) {
            free(s->buffer);
            s->buffer_size = (size_t)size;
            s->buffer = (unsigned char *)malloc(s->buffer_size + 1);
            ok = s->buffer != NULL && fread(s->buffer, 1, s->buffer_size, file) == s->buffer_size;
        }
    }
    fclose(file);
    return ok ? fmi2OK : -2;
}

static void print_reals(const char *what, const char *name, const fmi2Real *x, int n)
{
    int k;
    printf("%s %s", what, name);
    for (k = 0; k < n; ++k) printf(" %.17g", x[k]);
    printf("\n");
}

/* get_real/get_integer/get_boolean SLOT VR... */
static int get_values(Slot *s, const char *call, char **tok, int n)
{
    fmi2ValueReference vr[MAX_TOKENS];
    fmi2Real real[MAX_TOKENS];
    fmi2Integer integer[MAX_TOKENS];
    fmi2Boolean boolean[MAX_TOKENS];
    int k, status;
    for (k = 0; k < n; ++k) vr[k] = (fmi2ValueReference)strtoul(tok[k], NULL, 10);
    if (strcmp(call, "get_real") == 0) {
        status = s->get_real(s->c, vr, (size_t)n, real);
    } else if (strcmp(call, "get_integer") == 0) {
        status = s->get_integer(s->c, vr, (size_t)n, integer);
        for (k = 0; k < n; ++k) real[k] = integer[k];
    } else {
        status = s->get_boolean(s->c, vr, (size_t)n, boolean);
        for (k = 0; k < n; ++k) real[k] = boolean[k];
    }
    if (status <= fmi2Warning) print_reals(call, s->name, real, n);
    return status;
}

/* set_real/set_integer/set_boolean SLOT VR X ... */
static int set_values(Slot *s, const char *call, char **tok, int n)
{
    fmi2ValueReference vr[MAX_TOKENS];
    fmi2Real real[MAX_TOKENS];
    fmi2Integer integer[MAX_TOKENS];
    fmi2Boolean boolean[MAX_TOKENS];
    int k, m = n / 2;
    if (n % 2 != 0) return -2;
    for (k = 0; k < m; ++k) {
        vr[k] = (fmi2ValueReference)strtoul(tok[2 * k], NULL, 10);
        real[k] = strtod(tok[2 * k + 1], NULL);
        integer[k] = (fmi2Integer)strtol(tok[2 * k + 1], NULL, 10);
        boolean[k] = integer[k] != 0;
    }
    if (strcmp(call, "set_real") == 0) return s->set_real(s->c, vr, (size_t)m, real);
    if (strcmp(call, "set_integer") == 0) return s->set_integer(s->c, vr, (size_t)m, integer);
    return s->set_boolean(s->c, vr, (size_t)m, boolean);
}

static void put_u32(unsigned char *p, unsigned long value)
{
    int k;
    for (k = 0; k < 4; ++k) p[k] = (unsigned char)(value >> (8 * k));
}

/* the length field and the CRC-32 (zlib's) of a serialized state made consistent */
static void reseal(unsigned char *data, size_t size)
{
    unsigned long crc = 0xFFFFFFFFul;
    size_t k;
    int bit;
    put_u32(data + 12, (unsigned long)size);
    for (k = 0; k < size - 4; ++k) {
        crc ^= data[k];
        for (bit = 0; bit < 8; ++bit) crc = (crc >> 1) ^ (0xEDB88320ul & (0ul - (crc & 1ul)));
    }
    put_u32(data + size - 4, ~crc & 0xFFFFFFFFul);
}

/* one Gauss-Seidel step of every slot from t with step dt */
static int loop_step(Host *h, double t, double dt)
{
    int i, w, status;
    for (i = 0; i < h->n_slots; ++i) {
        Slot *s = &h->slot[i];
        for (w = 0; w < h->n_wires; ++w) {
            const Wire *wire = &h->wire[w];
            fmi2Real x;
            if (wire->to != i) continue;
            status = h->slot[wire->from].get_real(h->slot[wire->from].c, &wire->from_vr, 1, &x);
            if (status == fmi2OK) status = s->set_real(s->c, &wire->to_vr, 1, &x);
            if (status != fmi2OK) return status;
        }
        if ((status = s->do_step(s->c, t, dt, fmi2True)) != fmi2OK) return status;
    }
    return fmi2OK;
}

static int print_records(Host *h, double t)
{
    fmi2Real x[MAX_RECORDS];
    int r;
    for (r = 0; r < h->n_records; ++r) {
        const Slot *s = &h->slot[h->record[r].slot];
        int status = s->get_real(s->c, &h->record[r].vr, 1, &x[r]);
        if (status != fmi2OK) return status;
    }
    printf("record %.17g", t);
    for (r = 0; r < h->n_records; ++r) printf(" %.17g", x[r]);
    printf("\n");
    return fmi2OK;
}

static int run_loop(Host *h, double t0, double dt, long steps)
{
    long k;
    int status = fmi2OK;
    for (k = 0; k < steps && status == fmi2OK; ++k) {
        const double t = t0 + (double)k * dt;
        status = loop_step(h, t, dt);
        if (status == fmi2OK && h->n_records > 0) status = print_records(h, t + dt);
    }
    return status;
}

static int connect(Host *h, char **tok, int n, int record)
{
    int k;
    if (record) {
        const int s = n >= 2 ? find_slot(h, tok[1]) : -1;
        if (s < 0 || h->n_records + n - 2 > MAX_RECORDS) return -2;
        for (k = 2; k < n; ++k)
            h->record[h->n_records++] = (Record){s, (fmi2ValueReference)strtoul(tok[k], NULL, 10)};
        return fmi2OK;
    }
    if (n != 5 || h->n_wires == MAX_WIRES) return -2;
    h->wire[h->n_wires] = (Wire){find_slot(h, tok[1]), find_slot(h, tok[3]),
                                 (fmi2ValueReference)strtoul(tok[2], NULL, 10),
                                 (fmi2ValueReference)strtoul(tok[4], NULL, 10)};
    if (h->wire[h->n_wires].from < 0 || h->wire[h->n_wires].to < 0) return -2;
    h->n_wires++;
    return fmi2OK;
}

/* the calls on one slot: the status, or -2 for a line the host cannot read */
static int slot_call(Host *h, char **tok, int n)
{
    const int i = n >= 2 ? find_slot(h, tok[1]) : -1;
    Slot *s;
    if (i < 0) return -2;
    s = &h->slot[i];
    if (strcmp(tok[0], "setup") == 0 && n == 3)
        return s->setup(s->c, fmi2False, 0.0, strtod(tok[2], NULL), fmi2False, 0.0);
    if (strcmp(tok[0], "enter") == 0) return s->enter(s->c);
    if (strcmp(tok[0], "exit") == 0) return s->exit_init(s->c);
    if (strcmp(tok[0], "terminate") == 0) return s->terminate(s->c);
    if (strcmp(tok[0], "reset") == 0) return s->reset(s->c);
    if (strncmp(tok[0], "set_", 4) == 0) return set_values(s, tok[0], tok + 2, n - 2);
    if (strncmp(tok[0], "get_", 4) == 0) return get_values(s, tok[0], tok + 2, n - 2);
    if (strcmp(tok[0], "step") == 0 && n == 4)
        return s->do_step(s->c, strtod(tok[2], NULL), strtod(tok[3], NULL), fmi2True);
    if (strcmp(tok[0], "save") == 0) return save(s);
    if (strcmp(tok[0], "restore") == 0 && n <= 3) {
        const int from = n == 3 ? find_slot(h, tok[2]) : i;
        return from >= 0 ? restore(s, &h->slot[from]) : -2;
    }
    if (strcmp(tok[0], "damage") == 0 && n == 4 && s->buffer_size > 0) {
        long offset = strtol(tok[2], NULL, 10);
        if (offset < 0) offset += (long)s->buffer_size;
        if (offset < 0 || (size_t)offset >= s->buffer_size) return -2;
        s->buffer[offset] ^= (unsigned char)strtoul(tok[3], NULL, 10);
        return fmi2OK;
    }
    if (strcmp(tok[0], "reseal") == 0 && s->buffer_size >= 20) {
        reseal(s->buffer, s->buffer_size);
        return fmi2OK;
    }
    if (strcmp(tok[0], "truncate") == 0 && n == 3) {
        const size_t size = strtoul(tok[2], NULL, 10);
        if (size < s->buffer_size) s->buffer_size = size;
        return fmi2OK;
    }
    if ((strcmp(tok[0], "read") == 0 || strcmp(tok[0], "write") == 0) && n == 3)
        return file_buffer(s, tok[2], tok[0][0] == 'w');
    if (strcmp(tok[0], "free") == 0) {
        s->free_instance(s->c);
        s->c = NULL;
        return fmi2OK;
    }
    return -2;
}

static int call(Host *h, char **tok, int n)
{
    if (strcmp(tok[0], "load") == 0) return load(h, tok, n);
    if (strcmp(tok[0], "wire") == 0) return connect(h, tok, n, 0);
    if (strcmp(tok[0], "record") == 0) return connect(h, tok, n, 1);
    if (strcmp(tok[0], "loop") == 0 && n == 4)
        return run_loop(h, strtod(tok[1], NULL), strtod(tok[2], NULL), strtol(tok[3], NULL, 10));
    return slot_call(h, tok, n);
}

#define EXPECT_ANY (-4) /* ok or error */

/* the expected status of "-> NAME" (-1: null) */
static int expected_status(const char *name)
{
    int k;
    if (strcmp(name, "null") == 0) return -1;
    if (strcmp(name, "any") == 0) return EXPECT_ANY;
    for (k = 0; k <= fmi2Pending; ++k)
        if (strcmp(name, STATUS_NAME[k]) == 0) return k;
    return -3;
}

static int tokenize(char *line, char **tok)
{
    int n = 0;
    char *p;
    if ((p = strchr(line, '#')) != NULL) *p = '\0';
    for (p = strtok(line, " \t\r\n"); p != NULL && n < MAX_TOKENS; p = strtok(NULL, " \t\r\n"))
        tok[n++] = p;
    return n;
}

static void release(Host *h)
{
    int i;
    for (i = 0; i < h->n_slots; ++i) {
        if (h->slot[i].c != NULL) h->slot[i].free_instance(h->slot[i].c);
        free(h->slot[i].buffer);
        /* no dlclose: the sanitizers symbolize leaks and errors through the loaded library */
    }
}

int main(int argc, char **argv)
{
    static Host host;
    char line[LINE_SIZE], *tok[MAX_TOKENS];
    FILE *plan;
    int number = 0, bad = 0;
#ifdef _WIN32
    /* msvcrt writes a pipe unbuffered: under wine each printf would cost a server round trip */
    setvbuf(stdout, NULL, _IOFBF, 1 << 16);
#endif
    if (argc != 2 || (plan = fopen(argv[1], "r")) == NULL) {
        fprintf(stderr, "usage: host PLAN (a readable plan file)\n");
        return 2;
    }
    while (!bad && fgets(line, sizeof line, plan) != NULL) {
        int n = tokenize(line, tok), expected = fmi2OK, status;
        ++number;
        if (n == 0) continue;
        if (n >= 2 && strcmp(tok[n - 2], "->") == 0) {
            expected = expected_status(tok[n - 1]);
            n -= 2;
        }
        status = expected == -3 ? -2 : call(&host, tok, n);
        if (status == -2) {
            fprintf(stderr, "host: line %d: cannot read or run this call\n", number);
            bad = 1;
        } else if (status != expected &&
                   !(expected == EXPECT_ANY && (status == fmi2OK || status == fmi2Error))) {
            printf("mismatch line %d: %s returned %s, the plan expects %s\n", number, tok[0],
                   status == -1 ? "null" : STATUS_NAME[status],
                   expected == -1 ? "null" : expected == EXPECT_ANY ? "any" : STATUS_NAME[expected]);
            host.mismatches++;
        }
    }
    fclose(plan);
    release(&host);
    fflush(stdout);
    return bad ? 2 : host.mismatches ? 1 : 0;
}
