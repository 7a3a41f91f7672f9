/* aicosim FMU shim: binaries/linux64/<model>.so of every FMU that `aicosim build` makes.
 *
 * pythonfmu 0.7's Linux library does not link libpython, so a C/C++ host (ecos, libcosim's
 * command line, an FMI Library tool) fails to load it unless libpython is preloaded, and the
 * interpreter it starts takes its sys.path from whatever `python` is first on PATH.  This
 * library is what the host loads instead.  At the first fmi2Instantiate it
 *
 *   1. uses the Python already in the process if there is one (a Python host such as fmpy:
 *      `Py_IsInitialized` is found with dlsym(RTLD_DEFAULT, ...), which also covers a
 *      statically linked python executable), else loads the libpython recorded at build time
 *      (resources/aicosim_python.txt, `libpython=`; override: $AICOSIM_LIBPYTHON) with
 *      RTLD_GLOBAL, and starts the interpreter with the recorded program name (`executable=`,
 *      override: $AICOSIM_PYTHON), so that sys.path is that environment's (a venv included);
 *      the interpreter is started without signal handlers and is never finalised (see below);
 *   2. loads pythonfmu's own library, shipped next to this one as <model>_pythonfmu.so,
 *      and forwards every fmi2 function of the co-simulation interface to it.
 *
 * What it fixes on the way (pythonfmu 0.7 defects, see docs/using-the-fmus.md):
 *   - the resource location is percent-decoded completely (pythonfmu only replaces "%20",
 *     so a path with non-ASCII characters was not found and fmi2Instantiate then crashed on
 *     a null class); "file:/p", "file:///p" and "file://localhost/p" are accepted, and a
 *     missing resources folder is an error message, not a crash;
 *   - error and fatal messages reach the host's logger even when the host did not switch
 *     debug logging on (pythonfmu drops every message then, so a missing Python package was
 *     reported as a bare fmi2Fatal); other messages follow the host's logging setting;
 *   - exit-time double destruction: pythonfmu's static shared_ptr<PyState> is destroyed by
 *     the exit handlers and then assigned to by the library's destructor.  This library is
 *     never unloaded (-z nodelete) and never unloads pythonfmu's; an exit handler registered
 *     after pythonfmu's library was loaded (so it runs before pythonfmu's static destructor)
 *     resets the shared_ptr through pythonfmu's own finalizePythonInterpreter, and the later
 *     destructor and assignment act on an empty pointer.
 *
 * Nothing here is called per step except one indirection per forwarded call.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <wchar.h>

#define EXPORT __attribute__((visibility("default")))

typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char* fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void* (*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void*);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* One instance: the host's callbacks and logging setting, and pythonfmu's component. */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions ours;
    int host_logging;
} Shim;

/* ------------------------------------------------------------------ pythonfmu's functions */
#define FMI2_FORWARDED(X)                                                                       \
    X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetDebugLogging) X(fmi2SetupExperiment)          \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset)    \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString)                           \
    X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString)                           \
    X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize)      \
    X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) X(fmi2GetDirectionalDerivative)           \
    X(fmi2SetRealInputDerivatives) X(fmi2GetRealOutputDerivatives) X(fmi2DoStep)                  \
    X(fmi2CancelStep) X(fmi2GetStatus) X(fmi2GetRealStatus) X(fmi2GetIntegerStatus)               \
    X(fmi2GetBooleanStatus) X(fmi2GetStringStatus)

static struct {
    fmi2Component (*fmi2Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                     const fmi2CallbackFunctions*, fmi2Boolean, fmi2Boolean);
    void (*fmi2FreeInstance)(fmi2Component);
    fmi2Status (*fmi2SetDebugLogging)(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);
    fmi2Status (*fmi2SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*fmi2EnterInitializationMode)(fmi2Component);
    fmi2Status (*fmi2ExitInitializationMode)(fmi2Component);
    fmi2Status (*fmi2Terminate)(fmi2Component);
    fmi2Status (*fmi2Reset)(fmi2Component);
    fmi2Status (*fmi2GetReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
    fmi2Status (*fmi2GetInteger)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
    fmi2Status (*fmi2GetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
    fmi2Status (*fmi2GetString)(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
    fmi2Status (*fmi2SetReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
    fmi2Status (*fmi2SetInteger)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]);
    fmi2Status (*fmi2SetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Boolean[]);
    fmi2Status (*fmi2SetString)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[]);
    fmi2Status (*fmi2GetFMUstate)(fmi2Component, fmi2FMUstate*);
    fmi2Status (*fmi2SetFMUstate)(fmi2Component, fmi2FMUstate);
    fmi2Status (*fmi2FreeFMUstate)(fmi2Component, fmi2FMUstate*);
    fmi2Status (*fmi2SerializedFMUstateSize)(fmi2Component, fmi2FMUstate, size_t*);
    fmi2Status (*fmi2SerializeFMUstate)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
    fmi2Status (*fmi2DeSerializeFMUstate)(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate*);
    fmi2Status (*fmi2GetDirectionalDerivative)(fmi2Component, const fmi2ValueReference[], size_t,
                                               const fmi2ValueReference[], size_t, const fmi2Real[], fmi2Real[]);
    fmi2Status (*fmi2SetRealInputDerivatives)(fmi2Component, const fmi2ValueReference[], size_t,
                                              const fmi2Integer[], const fmi2Real[]);
    fmi2Status (*fmi2GetRealOutputDerivatives)(fmi2Component, const fmi2ValueReference[], size_t,
                                               const fmi2Integer[], fmi2Real[]);
    fmi2Status (*fmi2DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*fmi2CancelStep)(fmi2Component);
    fmi2Status (*fmi2GetStatus)(fmi2Component, const fmi2StatusKind, fmi2Status*);
    fmi2Status (*fmi2GetRealStatus)(fmi2Component, const fmi2StatusKind, fmi2Real*);
    fmi2Status (*fmi2GetIntegerStatus)(fmi2Component, const fmi2StatusKind, fmi2Integer*);
    fmi2Status (*fmi2GetBooleanStatus)(fmi2Component, const fmi2StatusKind, fmi2Boolean*);
    fmi2Status (*fmi2GetStringStatus)(fmi2Component, const fmi2StatusKind, fmi2String*);
} real;

/* Python's pre-initialisation configuration (cpython/initconfig.h, unchanged from 3.8 to 3.13 on
 * POSIX), declared here so that the shim needs no Python headers; the pad only adds safety. */
typedef struct {
    int _config_init, parse_argv, isolated, use_environment, configure_locale, coerce_c_locale,
        coerce_c_locale_warn, utf8_mode, dev_mode, allocator;
    int pad[16];
} PyPreConfig;
typedef struct {
    int _type;
    const char* func;
    const char* err_msg;
    int exitcode;
} PyStatus;

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static void* pythonfmu_lib = NULL;
static int started_python = 0;   /* this library started the interpreter (a C/C++ host) */

/* ---------------------------------------------------------------------------- messages */
static void say(const fmi2CallbackFunctions* f, fmi2String instance, fmi2Status status, const char* msg)
{
    if (f != NULL && f->logger != NULL)
        f->logger(f->componentEnvironment, instance, status, "logStatusError", msg);
    else
        fprintf(stderr, "%s: %s\n", instance ? instance : "aicosim FMU", msg);
}

/* pythonfmu is always instantiated with logging on; this decides what reaches the host. */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Shim* s = (Shim*)env;
    if (s == NULL || s->host.logger == NULL)
        return;
    if (s->host_logging || status >= fmi2Error)
        s->host.logger(s->host.componentEnvironment, instance, status, category, message);
}

/* ---------------------------------------------------------------------- resource location */
static int hexval(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* "file:///a%20b/r", "file://localhost/a b/r", "file:/a/r" or a plain path -> "/a b/r" (malloc'd). */
static char* resource_dir(const char* uri)
{
    const char* p = uri;
    if (p == NULL) return NULL;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            p = strchr(p, '/');            /* skip the authority (empty or "localhost") */
            if (p == NULL) return NULL;
        }
    }
    size_t n = strlen(p);
    char* out = malloc(n + 1);
    if (out == NULL) return NULL;
    size_t j = 0;
    for (size_t i = 0; i < n; ++i) {
        int hi, lo;
        if (p[i] == '%' && i + 2 < n && (hi = hexval(p[i + 1])) >= 0 && (lo = hexval(p[i + 2])) >= 0) {
            out[j++] = (char)(hi * 16 + lo);
            i += 2;
        } else {
            out[j++] = p[i];
        }
    }
    while (j > 1 && out[j - 1] == '/') --j;
    out[j] = '\0';
    return out;
}

/* "key=value" from resources/aicosim_python.txt (malloc'd), or NULL. */
static char* recorded(const char* dir, const char* key)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/aicosim_python.txt", dir);
    FILE* f = fopen(path, "r");
    if (f == NULL) return NULL;
    char line[4096];
    size_t k = strlen(key);
    char* found = NULL;
    while (fgets(line, sizeof line, f) != NULL) {
        if (strncmp(line, key, k) == 0 && line[k] == '=') {
            line[strcspn(line, "\r\n")] = '\0';
            found = strdup(line + k + 1);
            break;
        }
    }
    fclose(f);
    return found;
}

static int file_exists(const char* dir, const char* name)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    return access(path, R_OK) == 0;   /* one system call per fmi2Instantiate */
}

/* ------------------------------------------------------------------------------ Python */
static void shim_exit(void)
{
    /* Runs before pythonfmu's static destructors (registered later than they were). */
    if (started_python) {
        /* flush what the models printed; the interpreter itself is left to the process exit */
        int (*ensure)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
        void (*release)(int) = (void (*)(int))dlsym(RTLD_DEFAULT, "PyGILState_Release");
        int (*run)(const char*) = (int (*)(const char*))dlsym(RTLD_DEFAULT, "PyRun_SimpleString");
        if (ensure && release && run) {
            int g = ensure();
            run("import sys\nfor _s in (sys.stdout, sys.stderr):\n    try:\n        _s.flush()\n"
                "    except Exception:\n        pass\n");
            release(g);
        }
    }
    if (pythonfmu_lib != NULL) {
        void (*fin)(void) = (void (*)(void))dlsym(pythonfmu_lib, "finalizePythonInterpreter");
        if (fin != NULL) fin();
    }
}

static int start_python(const char* dir, char* err, size_t errlen)
{
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") == NULL) {
        char* lib = getenv("AICOSIM_LIBPYTHON") ? strdup(getenv("AICOSIM_LIBPYTHON")) : recorded(dir, "libpython");
        if (lib == NULL || lib[0] == '\0') {
            snprintf(err, errlen, "this FMU's model is Python and the host process has no Python: set "
                     "AICOSIM_LIBPYTHON to a shared libpython (the FMU was built with a Python that has none)");
            free(lib);
            return -1;
        }
        if (dlopen(lib, RTLD_NOW | RTLD_GLOBAL) == NULL) {
            snprintf(err, errlen, "this FMU's model is Python: cannot load libpython %s (%s); install that "
                     "Python or set AICOSIM_LIBPYTHON (and AICOSIM_PYTHON) to another one", lib, dlerror());
            free(lib);
            return -1;
        }
        free(lib);
    }
    int (*is_init)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_init == NULL) {
        snprintf(err, errlen, "the loaded libpython has no Py_IsInitialized");
        return -1;
    }
    if (!is_init()) {
        wchar_t* (*decode)(const char*, size_t*) = (wchar_t * (*)(const char*, size_t*)) dlsym(RTLD_DEFAULT, "Py_DecodeLocale");
        void (*set_name)(const wchar_t*) = (void (*)(const wchar_t*))dlsym(RTLD_DEFAULT, "Py_SetProgramName");
        void (*init)(int) = (void (*)(int))dlsym(RTLD_DEFAULT, "Py_InitializeEx");
        void* (*save)(void) = (void* (*)(void))dlsym(RTLD_DEFAULT, "PyEval_SaveThread");
        if (init == NULL || save == NULL) {
            snprintf(err, errlen, "the loaded libpython lacks Py_InitializeEx/PyEval_SaveThread");
            return -1;
        }
        /* As the python executable does (PEP 540): in the C/POSIX locale (a C host that did not call
         * setlocale) use UTF-8 for file names, or a resource path with non-ASCII characters cannot be
         * put on sys.path (Py_InitializeEx alone uses the compat configuration: ASCII there).  Python's
         * own configuration, without argv parsing and without coercing (changing) the host's locale. */
        void (*pre_init_config)(PyPreConfig*) = (void (*)(PyPreConfig*))dlsym(RTLD_DEFAULT, "PyPreConfig_InitPythonConfig");
        PyStatus (*pre_init)(const PyPreConfig*) = (PyStatus (*)(const PyPreConfig*))dlsym(RTLD_DEFAULT, "Py_PreInitialize");
        if (pre_init_config != NULL && pre_init != NULL) {
            PyPreConfig pc;
            memset(&pc, 0, sizeof pc);
            pre_init_config(&pc);
            pc.parse_argv = 0;
            pc.coerce_c_locale = 0;
            pc.coerce_c_locale_warn = 0;
            pc.utf8_mode = -1;
            pre_init(&pc);
        }
        char* exe = getenv("AICOSIM_PYTHON") ? strdup(getenv("AICOSIM_PYTHON")) : recorded(dir, "executable");
        if (exe != NULL && exe[0] != '\0' && decode != NULL && set_name != NULL) {
            wchar_t* w = decode(exe, NULL);   /* kept: Python keeps the pointer */
            if (w != NULL) set_name(w);
        }
        free(exe);
        init(0);          /* no signal handlers: Ctrl-C stays the host's */
        save();           /* release the GIL; pythonfmu takes it per call */
        started_python = 1;
    }
    return 0;
}

static int load_pythonfmu(char* err, size_t errlen)
{
    Dl_info info;
    if (dladdr((void*)&load_pythonfmu, &info) == 0 || info.dli_fname == NULL) {
        snprintf(err, errlen, "cannot find the FMU's own binary (dladdr)");
        return -1;
    }
    char path[4096];
    snprintf(path, sizeof path, "%s", info.dli_fname);
    size_t n = strlen(path);
    if (n < 3 || strcmp(path + n - 3, ".so") != 0 || n + 16 >= sizeof path) {
        snprintf(err, errlen, "unexpected FMU binary name %s", info.dli_fname);
        return -1;
    }
    strcpy(path + n - 3, "_pythonfmu.so");
    void* h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (h == NULL) {
        snprintf(err, errlen, "cannot load pythonfmu's library %s: %s", path, dlerror());
        return -1;
    }
#define LOAD(name)                                                                       \
    *(void**)(&real.name) = dlsym(h, #name);                                             \
    if (real.name == NULL) {                                                             \
        snprintf(err, errlen, "%s has no %s", path, #name);                              \
        return -1;                                                                       \
    }
    FMI2_FORWARDED(LOAD)
#undef LOAD
    pythonfmu_lib = h;
    atexit(shim_exit);
    return 0;
}

/* ------------------------------------------------------------------------ FMI functions */
EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char err[6000];
    char* dir = resource_dir(fmuResourceLocation);
    if (dir == NULL) {
        say(functions, instanceName, fmi2Error, "fmi2Instantiate: no usable resource location");
        return NULL;
    }
    if (!file_exists(dir, "slavemodule.txt")) {
        snprintf(err, sizeof err, "fmi2Instantiate: the FMU's resources are not at %s (resource location %s)",
                 dir, fmuResourceLocation);
        say(functions, instanceName, fmi2Error, err);
        free(dir);
        return NULL;
    }
    if (strstr(dir, "%20") != NULL) {   /* pythonfmu would turn it into a space */
        snprintf(err, sizeof err, "fmi2Instantiate: the FMU is unpacked under a path with a literal percent sign "
                 "followed by 20 (%s), which pythonfmu 0.7 reads as a space; unpack it elsewhere", dir);
        say(functions, instanceName, fmi2Error, err);
        free(dir);
        return NULL;
    }
    pthread_mutex_lock(&load_lock);
    int ok = 0;
    if (pythonfmu_lib != NULL)
        ok = 1;
    else if (start_python(dir, err, sizeof err) == 0 && load_pythonfmu(err, sizeof err) == 0)
        ok = 1;
    pthread_mutex_unlock(&load_lock);
    if (!ok) {
        say(functions, instanceName, fmi2Fatal, err);
        free(dir);
        return NULL;
    }
    Shim* s = calloc(1, sizeof *s);
    if (s == NULL) {
        free(dir);
        return NULL;
    }
    if (functions != NULL) s->host = *functions;
    s->ours = s->host;
    s->ours.logger = shim_logger;
    s->ours.componentEnvironment = s;
    s->host_logging = loggingOn;
    size_t n = strlen(dir);
    char* uri = malloc(n + 8);
    if (uri == NULL) {
        free(dir);
        free(s);
        return NULL;
    }
    memcpy(uri, "file://", 7);
    memcpy(uri + 7, dir, n + 1);
    free(dir);
    s->inner = real.fmi2Instantiate(instanceName, fmuType, fmuGUID, uri, &s->ours, visible, 1);
    free(uri);
    if (s->inner == NULL) {
        free(s);
        return NULL;
    }
    return s;
}

#define INNER(c) (((Shim*)(c))->inner)
#define GUARD(c) if ((c) == NULL) return fmi2Error

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    if (c == NULL) return;
    real.fmi2FreeInstance(INNER(c));
    free(c);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String cats[])
{
    GUARD(c);
    ((Shim*)c)->host_logging = loggingOn;
    return loggingOn ? real.fmi2SetDebugLogging(INNER(c), 1, n, cats) : real.fmi2SetDebugLogging(INNER(c), 1, 0, NULL);
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                                      fmi2Boolean stopDef, fmi2Real stop)
{ GUARD(c); return real.fmi2SetupExperiment(INNER(c), tolDef, tol, start, stopDef, stop); }
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{ GUARD(c); return real.fmi2EnterInitializationMode(INNER(c)); }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{ GUARD(c); return real.fmi2ExitInitializationMode(INNER(c)); }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { GUARD(c); return real.fmi2Terminate(INNER(c)); }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { GUARD(c); return real.fmi2Reset(INNER(c)); }

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ GUARD(c); return real.fmi2GetReal(INNER(c), vr, n, v); }
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ GUARD(c); return real.fmi2GetInteger(INNER(c), vr, n, v); }
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ GUARD(c); return real.fmi2GetBoolean(INNER(c), vr, n, v); }
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ GUARD(c); return real.fmi2GetString(INNER(c), vr, n, v); }
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ GUARD(c); return real.fmi2SetReal(INNER(c), vr, n, v); }
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ GUARD(c); return real.fmi2SetInteger(INNER(c), vr, n, v); }
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ GUARD(c); return real.fmi2SetBoolean(INNER(c), vr, n, v); }
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ GUARD(c); return real.fmi2SetString(INNER(c), vr, n, v); }

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* s)
{ GUARD(c); return real.fmi2GetFMUstate(INNER(c), s); }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{ GUARD(c); return real.fmi2SetFMUstate(INNER(c), s); }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s)
{ GUARD(c); return real.fmi2FreeFMUstate(INNER(c), s); }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t* size)
{ GUARD(c); return real.fmi2SerializedFMUstateSize(INNER(c), s, size); }
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size)
{ GUARD(c); return real.fmi2SerializeFMUstate(INNER(c), s, b, size); }
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate* s)
{ GUARD(c); return real.fmi2DeSerializeFMUstate(INNER(c), b, size, s); }
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                               fmi2Real df[])
{ GUARD(c); return real.fmi2GetDirectionalDerivative(INNER(c), u, nu, z, nz, dv, df); }

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real v[])
{ GUARD(c); return real.fmi2SetRealInputDerivatives(INNER(c), vr, n, order, v); }
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real v[])
{ GUARD(c); return real.fmi2GetRealOutputDerivatives(INNER(c), vr, n, order, v); }
EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior)
{ GUARD(c); return real.fmi2DoStep(INNER(c), t, h, noPrior); }
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { GUARD(c); return real.fmi2CancelStep(INNER(c)); }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status* v)
{ GUARD(c); return real.fmi2GetStatus(INNER(c), k, v); }
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real* v)
{ GUARD(c); return real.fmi2GetRealStatus(INNER(c), k, v); }
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer* v)
{ GUARD(c); return real.fmi2GetIntegerStatus(INNER(c), k, v); }
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v)
{ GUARD(c); return real.fmi2GetBooleanStatus(INNER(c), k, v); }
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String* v)
{ GUARD(c); return real.fmi2GetStringStatus(INNER(c), k, v); }
