/* A minimal non-Python FMI 3.0 Co-Simulation host, the FMI 3 twin of fmi2_host.c: proves that
 * the agc-cosim FMI 3 FMUs run, and the process exits 0, outside any Python process.
 *
 *   fmi3_host [options] -f UNZIPDIR:MODEL_ID:TOKEN [-f ...] [-2 UNZIPDIR:MODEL_ID:GUID ...]
 *     -2 ...          an FMI 2.0 FMU (binaries/linux64/MODEL_ID.so) in the same process: a mixed
 *                     system; FMUs are numbered in the order given, whatever their version
 *     -s I:VR=VALUE   set Float64 VR of FMU I (0-based) before initialisation
 *     -c I:VR>J:VR    connect output VR of FMU I to input VR of FMU J (Jacobi, each step)
 *     -o I:VR         print Float64 VR of FMU I at the end ("OUT I VR VALUE")
 *     -t SECONDS      stop time (default 1), -h STEP step size (default 1e-3)
 *     -n N            instantiate each FMU N times in turn (default 1); the last one runs
 *     -k              keep the instances: no fmi3FreeInstance and no dlclose before exit
 *     -K              free the instances but never dlclose the libraries
 *     -r              state round trip: after half the run, get and serialise the state, run
 *                     to the end, deserialise and set it, run the second half again; prints
 *                     "SAME" when every -o value is bit-identical, else "DIFFERENT" (FMI 3
 *                     FMUs only)
 *
 * Each FMU's binaries/x86_64-linux/MODEL_ID.so is dlopen'ed and its functions are taken by
 * name. The logger prints every message ("LOG instance status category: message"). Any status
 * other than fmi3OK is fatal for the host: it prints "FAIL ..." and returns 2. Libraries are
 * closed in reverse order of opening.
 * Compile: gcc -std=c99 -O1 -I<fmpy>/c-code fmi3_host.c -o fmi3_host -ldl
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define MAX_FMUS 8
#define MAX_ITEMS 64

typedef struct {
    const char *dir, *id, *token;
    char name[64];
    int fmi2;  /* an FMI 2.0 FMU: the fmi2 calls below, the fmi3 ones unused */
    void *lib;
    fmi3Instance c;
    fmi2InstantiateTYPE *instantiate2;
    fmi2FreeInstanceTYPE *freeInstance2;
    fmi2SetupExperimentTYPE *setupExperiment2;
    fmi2EnterInitializationModeTYPE *enterInitializationMode2;
    fmi2ExitInitializationModeTYPE *exitInitializationMode2;
    fmi2TerminateTYPE *terminate2;
    fmi2SetRealTYPE *setReal2;
    fmi2GetRealTYPE *getReal2;
    fmi2DoStepTYPE *doStep2;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *freeInstance;
    fmi3EnterInitializationModeTYPE *enterInitializationMode;
    fmi3ExitInitializationModeTYPE *exitInitializationMode;
    fmi3TerminateTYPE *terminate;
    fmi3SetFloat64TYPE *setFloat64;
    fmi3GetFloat64TYPE *getFloat64;
    fmi3DoStepTYPE *doStep;
    fmi3GetFMUStateTYPE *getFMUState;
    fmi3SetFMUStateTYPE *setFMUState;
    fmi3FreeFMUStateTYPE *freeFMUState;
    fmi3SerializedFMUStateSizeTYPE *serializedFMUStateSize;
    fmi3SerializeFMUStateTYPE *serializeFMUState;
    fmi3DeserializeFMUStateTYPE *deserializeFMUState;
} Fmu;

typedef struct { int fmu; fmi3ValueReference vr; double value; } SetItem;
typedef struct { int from; fmi3ValueReference out; int to; fmi3ValueReference in; } Link;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    printf("LOG %s %d %s: %s\n", env ? ((const Fmu *)env)->name : "?", (int)status,
           category ? category : "", message ? message : "");
    fflush(stdout);
}

static void logger2(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    (void)env;
    printf("LOG %s %d %s: %s\n", instance ? instance : "?", (int)status,
           category ? category : "", message ? message : "");
    fflush(stdout);
}

static const fmi2CallbackFunctions callbacks2 = {logger2, calloc, free, NULL, NULL};

static void *load(void *lib, const char *id, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "FAIL %s: no symbol %s\n", id, name);
        exit(2);
    }
    return f;
}

static int check(fmi3Status s, const char *call, const Fmu *f) {
    if (s == fmi3OK) return 1;
    printf("FAIL %s returned status %d for %s\n", call, (int)s, f->id);
    return 0;
}

static void parse_fmu(char *arg, Fmu *f) {
    char *a = strtok(arg, ":"), *b = strtok(NULL, ":"), *c = strtok(NULL, "");
    if (!a || !b || !c) { fprintf(stderr, "bad -f %s\n", arg); exit(64); }
    f->dir = a; f->id = b; f->token = c;
}

#define LOAD(f, field, type, symbol) f->field = (type *)load(f->lib, f->id, symbol)

static void open_fmu(Fmu *f) {
    char path[4096];
    snprintf(path, sizeof path, f->fmi2 ? "%s/binaries/linux64/%s.so"
             : "%s/binaries/x86_64-linux/%s.so", f->dir, f->id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) { printf("FAIL dlopen: %s\n", dlerror()); exit(2); }
    if (f->fmi2) {
        LOAD(f, instantiate2, fmi2InstantiateTYPE, "fmi2Instantiate");
        LOAD(f, freeInstance2, fmi2FreeInstanceTYPE, "fmi2FreeInstance");
        LOAD(f, setupExperiment2, fmi2SetupExperimentTYPE, "fmi2SetupExperiment");
        LOAD(f, enterInitializationMode2, fmi2EnterInitializationModeTYPE,
             "fmi2EnterInitializationMode");
        LOAD(f, exitInitializationMode2, fmi2ExitInitializationModeTYPE,
             "fmi2ExitInitializationMode");
        LOAD(f, terminate2, fmi2TerminateTYPE, "fmi2Terminate");
        LOAD(f, setReal2, fmi2SetRealTYPE, "fmi2SetReal");
        LOAD(f, getReal2, fmi2GetRealTYPE, "fmi2GetReal");
        LOAD(f, doStep2, fmi2DoStepTYPE, "fmi2DoStep");
        return;
    }
    LOAD(f, instantiate, fmi3InstantiateCoSimulationTYPE, "fmi3InstantiateCoSimulation");
    LOAD(f, freeInstance, fmi3FreeInstanceTYPE, "fmi3FreeInstance");
    LOAD(f, enterInitializationMode, fmi3EnterInitializationModeTYPE,
         "fmi3EnterInitializationMode");
    LOAD(f, exitInitializationMode, fmi3ExitInitializationModeTYPE, "fmi3ExitInitializationMode");
    LOAD(f, terminate, fmi3TerminateTYPE, "fmi3Terminate");
    LOAD(f, setFloat64, fmi3SetFloat64TYPE, "fmi3SetFloat64");
    LOAD(f, getFloat64, fmi3GetFloat64TYPE, "fmi3GetFloat64");
    LOAD(f, doStep, fmi3DoStepTYPE, "fmi3DoStep");
    LOAD(f, getFMUState, fmi3GetFMUStateTYPE, "fmi3GetFMUState");
    LOAD(f, setFMUState, fmi3SetFMUStateTYPE, "fmi3SetFMUState");
    LOAD(f, freeFMUState, fmi3FreeFMUStateTYPE, "fmi3FreeFMUState");
    LOAD(f, serializedFMUStateSize, fmi3SerializedFMUStateSizeTYPE,
         "fmi3SerializedFMUStateSize");
    LOAD(f, serializeFMUState, fmi3SerializeFMUStateTYPE, "fmi3SerializeFMUState");
    LOAD(f, deserializeFMUState, fmi3DeserializeFMUStateTYPE, "fmi3DeserializeFMUState");
}

static fmi3Instance instantiate(Fmu *f, int k) {
    char resources[4200];
    if (f->fmi2) {
        snprintf(resources, sizeof resources, "file://%s/resources", f->dir);
        snprintf(f->name, sizeof f->name, "%s_%d", f->id, k);
        fmi2Component c = f->instantiate2(f->name, fmi2CoSimulation, f->token, resources,
                                          &callbacks2, fmi2False, fmi2True);
        if (!c) { printf("FAIL fmi2Instantiate returned NULL for %s\n", f->id); exit(2); }
        return c;
    }
    snprintf(resources, sizeof resources, "%s/resources/", f->dir);
    snprintf(f->name, sizeof f->name, "%s_%d", f->id, k);
    fmi3Instance c = f->instantiate(f->name, f->token, resources, fmi3False, fmi3True, fmi3False,
                                    fmi3False, NULL, 0, f, logger, NULL);
    if (!c) { printf("FAIL fmi3InstantiateCoSimulation returned NULL for %s\n", f->id); exit(2); }
    return c;
}

/* The calls of either version: an fmi2Status and an fmi3Status agree on 0 = OK. */
static int set_value(Fmu *f, fmi3ValueReference vr, double value) {
    if (f->fmi2) return check((fmi3Status)f->setReal2(f->c, &vr, 1, &value), "fmi2SetReal", f);
    return check(f->setFloat64(f->c, &vr, 1, &value, 1), "fmi3SetFloat64", f);
}

static int get_value(Fmu *f, fmi3ValueReference vr, double *value) {
    if (f->fmi2) return check((fmi3Status)f->getReal2(f->c, &vr, 1, value), "fmi2GetReal", f);
    return check(f->getFloat64(f->c, &vr, 1, value, 1), "fmi3GetFloat64", f);
}

static int do_step(Fmu *f, double t, double h) {
    fmi3Boolean event, stop, early;
    fmi3Float64 last;
    if (f->fmi2) return check((fmi3Status)f->doStep2(f->c, t, h, fmi2True), "fmi2DoStep", f);
    return check(f->doStep(f->c, t, h, fmi3False, &event, &stop, &early, &last), "fmi3DoStep",
                 f);
}

static void free_instance(Fmu *f, fmi3Instance c) {
    if (f->fmi2) f->freeInstance2(c); else f->freeInstance(c);
}

/* Steps k0..k1-1 of the Jacobi loop; 0 on a failed call. */
static int run(Fmu *fmus, int nf, const Link *links, int nl, long k0, long k1, double h) {
    for (long k = k0; k < k1; k++) {
        double value[MAX_ITEMS];
        for (int j = 0; j < nl; j++)  /* read every output first: Jacobi coupling */
            if (!get_value(&fmus[links[j].from], links[j].out, &value[j])) return 0;
        for (int j = 0; j < nl; j++)
            if (!set_value(&fmus[links[j].to], links[j].in, value[j])) return 0;
        for (int i = 0; i < nf; i++)
            if (!do_step(&fmus[i], k * h, h)) return 0;
    }
    return 1;
}

static int read_outs(Fmu *fmus, const SetItem *outs, int no, double *values) {
    for (int j = 0; j < no; j++)
        if (!get_value(&fmus[outs[j].fmu], outs[j].vr, &values[j])) return 0;
    return 1;
}

/* Serialise each FMU's state into a buffer and back (what a host saving a run to disk does). */
static int round_trip(Fmu *fmus, int nf, fmi3FMUState *states) {
    for (int i = 0; i < nf; i++) {
        Fmu *f = &fmus[i];
        size_t size = 0;
        if (!check(f->serializedFMUStateSize(f->c, states[i], &size),
                   "fmi3SerializedFMUStateSize", f)) return 0;
        fmi3Byte *bytes = malloc(size);
        if (!check(f->serializeFMUState(f->c, states[i], bytes, size), "fmi3SerializeFMUState", f) ||
            !check(f->freeFMUState(f->c, &states[i]), "fmi3FreeFMUState", f) ||
            !check(f->deserializeFMUState(f->c, bytes, size, &states[i]),
                   "fmi3DeserializeFMUState", f) ||
            !check(f->setFMUState(f->c, states[i]), "fmi3SetFMUState", f)) return 0;
        free(bytes);
        if (!check(f->freeFMUState(f->c, &states[i]), "fmi3FreeFMUState", f)) return 0;
    }
    return 1;
}

int main(int argc, char **argv) {
    Fmu fmus[MAX_FMUS];
    SetItem sets[MAX_ITEMS], outs[MAX_ITEMS];
    Link links[MAX_ITEMS];
    fmi3FMUState states[MAX_FMUS];
    int nf = 0, ns = 0, no = 0, nl = 0, repeat = 1, keep = 0, no_dlclose = 0, trip = 0;
    double stop = 1.0, h = 1e-3, first[MAX_ITEMS], second[MAX_ITEMS];
    memset(fmus, 0, sizeof fmus);

    for (int i = 1; i < argc; i++) {
        const char *o = argv[i];
        char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(o, "-k")) { keep = 1; continue; }
        if (!strcmp(o, "-K")) { no_dlclose = 1; continue; }
        if (!strcmp(o, "-r")) { trip = 1; continue; }
        if (!v) { fprintf(stderr, "option %s needs a value\n", o); return 64; }
        i++;
        if (!strcmp(o, "-f") && nf < MAX_FMUS) parse_fmu(v, &fmus[nf++]);
        else if (!strcmp(o, "-2") && nf < MAX_FMUS) { fmus[nf].fmi2 = 1; parse_fmu(v, &fmus[nf++]); }
        else if (!strcmp(o, "-s") && ns < MAX_ITEMS) {
            if (sscanf(v, "%d:%u=%lf", &sets[ns].fmu, &sets[ns].vr, &sets[ns].value) != 3)
                { fprintf(stderr, "bad -s %s\n", v); return 64; }
            ns++;
        } else if (!strcmp(o, "-o") && no < MAX_ITEMS) {
            if (sscanf(v, "%d:%u", &outs[no].fmu, &outs[no].vr) != 2)
                { fprintf(stderr, "bad -o %s\n", v); return 64; }
            no++;
        } else if (!strcmp(o, "-c") && nl < MAX_ITEMS) {
            Link *l = &links[nl++];
            if (sscanf(v, "%d:%u>%d:%u", &l->from, &l->out, &l->to, &l->in) != 4)
                { fprintf(stderr, "bad -c %s\n", v); return 64; }
        } else if (!strcmp(o, "-t")) stop = atof(v);
        else if (!strcmp(o, "-h")) h = atof(v);
        else if (!strcmp(o, "-n")) repeat = atoi(v);
        else { fprintf(stderr, "unknown option %s\n", o); return 64; }
    }
    if (nf == 0) { fprintf(stderr, "no FMU given (-f)\n"); return 64; }

    for (int i = 0; i < nf; i++) {
        open_fmu(&fmus[i]);
        for (int k = 1; k < repeat; k++) free_instance(&fmus[i], instantiate(&fmus[i], k));
        fmus[i].c = instantiate(&fmus[i], repeat);
    }
    for (int i = 0; i < nf; i++) {
        Fmu *f = &fmus[i];
        if (f->fmi2 && !check((fmi3Status)f->setupExperiment2(f->c, fmi2False, 0.0, 0.0, fmi2True,
                                                              stop), "fmi2SetupExperiment", f))
            return 2;
        for (int j = 0; j < ns; j++)
            if (sets[j].fmu == i && !set_value(f, sets[j].vr, sets[j].value)) return 2;
        if (f->fmi2) {
            if (!check((fmi3Status)f->enterInitializationMode2(f->c),
                       "fmi2EnterInitializationMode", f) ||
                !check((fmi3Status)f->exitInitializationMode2(f->c),
                       "fmi2ExitInitializationMode", f)) return 2;
            continue;
        }
        if (!check(f->enterInitializationMode(f->c, fmi3False, 0.0, 0.0, fmi3True, stop),
                   "fmi3EnterInitializationMode", f) ||
            !check(f->exitInitializationMode(f->c), "fmi3ExitInitializationMode", f)) return 2;
    }
    long steps = (long)(stop / h + 0.5), half = trip ? steps / 2 : steps;
    if (!run(fmus, nf, links, nl, 0, half, h)) return 2;
    if (trip) {
        for (int i = 0; i < nf; i++)
            if (fmus[i].fmi2) { fprintf(stderr, "-r takes FMI 3 FMUs only\n"); return 64; }
        for (int i = 0; i < nf; i++)
            if (!check(fmus[i].getFMUState(fmus[i].c, &states[i]), "fmi3GetFMUState", &fmus[i]))
                return 2;
        if (!run(fmus, nf, links, nl, half, steps, h) || !read_outs(fmus, outs, no, first) ||
            !round_trip(fmus, nf, states) || !run(fmus, nf, links, nl, half, steps, h) ||
            !read_outs(fmus, outs, no, second)) return 2;
        printf("%s\n", memcmp(first, second, no * sizeof(double)) ? "DIFFERENT" : "SAME");
    }
    for (int j = 0; j < no; j++) {
        double value;
        if (!read_outs(fmus, &outs[j], 1, &value)) return 2;
        printf("OUT %d %u %.17g\n", outs[j].fmu, outs[j].vr, value);
    }
    for (int i = 0; i < nf; i++)
        if (!(fmus[i].fmi2 ? check((fmi3Status)fmus[i].terminate2(fmus[i].c), "fmi2Terminate",
                                   &fmus[i])
                           : check(fmus[i].terminate(fmus[i].c), "fmi3Terminate", &fmus[i])))
            return 2;
    if (!keep) {
        for (int i = nf - 1; i >= 0; i--) {
            free_instance(&fmus[i], fmus[i].c);
            if (!no_dlclose) dlclose(fmus[i].lib);
        }
    }
    printf("DONE %ld steps\n", steps);
    fflush(stdout);
    return 0;
}
