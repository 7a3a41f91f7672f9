/* A minimal FMI 2.0 co-simulation host in C, for the tests (tests/test_native.py compiles it).
 *
 *   c_host UNZIPDIR MODEL GUID STEP NSTEPS [set:VR=VALUE ...] VR...
 *
 * dlopens UNZIPDIR/binaries/linux64/MODEL.so, instantiates it (resource location: a percent-
 * encoded file:// URI of UNZIPDIR/resources, as FMI 2.0 asks), sets the given Real inputs or
 * parameters, initialises, steps NSTEPS times of STEP, saves/serialises/restores the FMU state
 * once midway, and prints "t v1 v2 ..." (%.17g) for the Real variables VR... at t = 0 and after
 * every step; then terminates, frees, dlcloses and returns from main (a normal exit, with the
 * C exit handlers).  Log messages go to stderr.  Exit code 0 on success, 1 on an FMI error.
 * Nothing of Python: the FMU must find it by itself.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void* fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef struct {
    void (*logger)(void*, const char*, int, const char*, const char*, ...);
    void* (*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void*);
    void (*stepFinished)(void*, int);
    void* componentEnvironment;
} fmi2CallbackFunctions;

static void logger(void* env, const char* name, int status, const char* cat, const char* msg, ...)
{
    (void)env;
    fprintf(stderr, "[%s] status %d %s: %s\n", name ? name : "?", status, cat ? cat : "", msg ? msg : "");
}

static void* sym(void* h, const char* name)
{
    void* f = dlsym(h, name);
    if (f == NULL) {
        fprintf(stderr, "c_host: missing %s\n", name);
        exit(1);
    }
    return f;
}

#define CHECK(call)                                                          \
    do {                                                                     \
        fmi2Status st_ = (call);                                             \
        if (st_ > 1) {                                                       \
            fprintf(stderr, "c_host: %s returned %d\n", #call, st_);         \
            return 1;                                                        \
        }                                                                    \
    } while (0)

int main(int argc, char** argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: c_host UNZIPDIR MODEL GUID STEP NSTEPS [set:VR=VALUE ...] VR...\n");
        return 2;
    }
    const char* dir = argv[1];
    const char* model = argv[2];
    const char* guid = argv[3];
    double h = atof(argv[4]);
    int n = atoi(argv[5]);
    fmi2ValueReference sets[64], outs[64];
    double setv[64];
    int nset = 0, nout = 0;
    for (int i = 6; i < argc && nset < 64 && nout < 64; ++i) {
        if (strncmp(argv[i], "set:", 4) == 0) {
            char* eq = strchr(argv[i], '=');
            sets[nset] = (fmi2ValueReference)strtoul(argv[i] + 4, NULL, 10);
            setv[nset++] = atof(eq + 1);
        } else {
            outs[nout++] = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
        }
    }

    char lib[8192];
    snprintf(lib, sizeof lib, "%s/binaries/linux64/%s.so", dir, model);
    void* h_lib = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (h_lib == NULL) {
        fprintf(stderr, "c_host: dlopen %s: %s\n", lib, dlerror());
        return 1;
    }
    /* file:// URI, every byte outside [A-Za-z0-9/._-] percent-encoded */
    char uri[3 * 8192 + 16] = "file://";
    char res[8192];
    snprintf(res, sizeof res, "%s/resources", dir);
    size_t j = strlen(uri);
    for (const unsigned char* p = (const unsigned char*)res; *p; ++p) {
        if ((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') ||
            strchr("/._-", *p) != NULL)
            uri[j++] = (char)*p;
        else
            j += (size_t)sprintf(uri + j, "%%%02X", *p);
    }
    uri[j] = '\0';

    fmi2Component (*instantiate)(const char*, int, const char*, const char*, const fmi2CallbackFunctions*, int, int) =
        sym(h_lib, "fmi2Instantiate");
    fmi2Status (*setup)(fmi2Component, int, double, double, int, double) = sym(h_lib, "fmi2SetupExperiment");
    fmi2Status (*enter)(fmi2Component) = sym(h_lib, "fmi2EnterInitializationMode");
    fmi2Status (*exit_init)(fmi2Component) = sym(h_lib, "fmi2ExitInitializationMode");
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference*, size_t, const double*) = sym(h_lib, "fmi2SetReal");
    fmi2Status (*get_real)(fmi2Component, const fmi2ValueReference*, size_t, double*) = sym(h_lib, "fmi2GetReal");
    fmi2Status (*do_step)(fmi2Component, double, double, int) = sym(h_lib, "fmi2DoStep");
    fmi2Status (*get_state)(fmi2Component, void**) = sym(h_lib, "fmi2GetFMUstate");
    fmi2Status (*set_state)(fmi2Component, void*) = sym(h_lib, "fmi2SetFMUstate");
    fmi2Status (*free_state)(fmi2Component, void**) = sym(h_lib, "fmi2FreeFMUstate");
    fmi2Status (*state_size)(fmi2Component, void*, size_t*) = sym(h_lib, "fmi2SerializedFMUstateSize");
    fmi2Status (*serialize)(fmi2Component, void*, char*, size_t) = sym(h_lib, "fmi2SerializeFMUstate");
    fmi2Status (*deserialize)(fmi2Component, const char*, size_t, void**) = sym(h_lib, "fmi2DeSerializeFMUstate");
    fmi2Status (*terminate)(fmi2Component) = sym(h_lib, "fmi2Terminate");
    void (*free_instance)(fmi2Component) = sym(h_lib, "fmi2FreeInstance");

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("c_host", 1, guid, uri, &cb, 0, 0);
    if (c == NULL) {
        fprintf(stderr, "c_host: fmi2Instantiate failed\n");
        return 1;
    }
    CHECK(setup(c, 0, 0.0, 0.0, 0, 0.0));
    if (nset) CHECK(set_real(c, sets, (size_t)nset, setv));
    CHECK(enter(c));
    CHECK(exit_init(c));
    double v[64];
    for (int k = 0; k <= n; ++k) {
        double t = k * h;
        if (k > 0) CHECK(do_step(c, (k - 1) * h, h, 1));
        if (k == n / 2 && n > 1) {   /* state round trip through its serialised form: must not change the run */
            void* s = NULL;
            void* s2 = NULL;
            size_t size = 0;
            CHECK(get_state(c, &s));
            CHECK(state_size(c, s, &size));
            char* buf = malloc(size);
            CHECK(serialize(c, s, buf, size));
            CHECK(deserialize(c, buf, size, &s2));
            CHECK(set_state(c, s2));
            CHECK(free_state(c, &s));
            CHECK(free_state(c, &s2));
            free(buf);
        }
        CHECK(get_real(c, outs, (size_t)nout, v));
        printf("%.17g", t);
        for (int i = 0; i < nout; ++i) printf(" %.17g", v[i]);
        printf("\n");
    }
    CHECK(terminate(c));
    free_instance(c);
    dlclose(h_lib);
    fflush(stdout);
    return 0;
}
