/* A minimal non-Python FMI 2.0 Co-Simulation host: proves that the agc-cosim FMUs run, and the
 * process exits 0, outside any Python process.
 *
 *   fmi2_host [options] -f UNZIPDIR:MODEL_ID:GUID [-f ...]
 *     -s I:VR=VALUE   set real VR of FMU I (0-based) before initialisation
 *     -c I:VR>J:VR    connect output VR of FMU I to input VR of FMU J (Jacobi, each step)
 *     -o I:VR         print real VR of FMU I at the end ("OUT I VR VALUE")
 *     -t SECONDS      stop time (default 1), -h STEP step size (default 1e-3)
 *     -n N            instantiate each FMU N times in turn (default 1); the last one runs
 *     -k              keep the instances: no fmi2FreeInstance and no dlclose before exit
 *     -K              free the instances but never dlclose the libraries
 *
 * Each FMU's binaries/linux64/MODEL_ID.so is dlopen'ed and its functions are taken by name.
 * The logger prints every message ("LOG instance status category: message"). Any status other
 * than fmi2OK is fatal for the host: it prints "FAIL ..." and returns 2. Libraries are closed
 * in reverse order of opening: with pythonfmu the first library loaded owns the embedded
 * interpreter and finalises it when it is unloaded.
 * Compile: gcc -std=c99 -O1 -I<fmpy>/c-code fmi2_host.c -o fmi2_host -ldl
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#define MAX_FMUS 8
#define MAX_ITEMS 64

typedef struct {
    const char *dir, *id, *guid;
    void *lib;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2DoStepTYPE *doStep;
} Fmu;

typedef struct { int fmu; fmi2ValueReference vr; double value; } SetItem;
typedef struct { int from; fmi2ValueReference out; int to; fmi2ValueReference in; } Link;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    printf("LOG %s %d %s: %s\n", instance ? instance : "?", (int)status,
           category ? category : "", message ? message : "");
    fflush(stdout);
}

static void *load(void *lib, const char *id, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "FAIL %s: no symbol %s\n", id, name);
        exit(2);
    }
    return f;
}

static int check(fmi2Status s, const char *call, const Fmu *f) {
    if (s == fmi2OK) return 1;
    printf("FAIL %s returned status %d for %s\n", call, (int)s, f->id);
    return 0;
}

static void parse_fmu(char *arg, Fmu *f) {
    char *a = strtok(arg, ":"), *b = strtok(NULL, ":"), *c = strtok(NULL, "");
    if (!a || !b || !c) { fprintf(stderr, "bad -f %s\n", arg); exit(64); }
    f->dir = a; f->id = b; f->guid = c;
}

static void open_fmu(Fmu *f) {
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", f->dir, f->id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) { printf("FAIL dlopen: %s\n", dlerror()); exit(2); }
    f->instantiate = (fmi2InstantiateTYPE *)load(f->lib, f->id, "fmi2Instantiate");
    f->freeInstance = (fmi2FreeInstanceTYPE *)load(f->lib, f->id, "fmi2FreeInstance");
    f->setupExperiment = (fmi2SetupExperimentTYPE *)load(f->lib, f->id, "fmi2SetupExperiment");
    f->enterInitializationMode = (fmi2EnterInitializationModeTYPE *)load(
        f->lib, f->id, "fmi2EnterInitializationMode");
    f->exitInitializationMode = (fmi2ExitInitializationModeTYPE *)load(
        f->lib, f->id, "fmi2ExitInitializationMode");
    f->terminate = (fmi2TerminateTYPE *)load(f->lib, f->id, "fmi2Terminate");
    f->setReal = (fmi2SetRealTYPE *)load(f->lib, f->id, "fmi2SetReal");
    f->getReal = (fmi2GetRealTYPE *)load(f->lib, f->id, "fmi2GetReal");
    f->doStep = (fmi2DoStepTYPE *)load(f->lib, f->id, "fmi2DoStep");
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static fmi2Component instantiate(Fmu *f, int k) {
    char resources[4200], name[64];
    snprintf(resources, sizeof resources, "file://%s/resources", f->dir);
    snprintf(name, sizeof name, "%s_%d", f->id, k);
    fmi2Component c = f->instantiate(name, fmi2CoSimulation, f->guid, resources, &callbacks,
                                     fmi2False, fmi2True);
    if (!c) { printf("FAIL fmi2Instantiate returned NULL for %s\n", f->id); exit(2); }
    return c;
}

int main(int argc, char **argv) {
    Fmu fmus[MAX_FMUS];
    SetItem sets[MAX_ITEMS], outs[MAX_ITEMS];
    Link links[MAX_ITEMS];
    int nf = 0, ns = 0, no = 0, nl = 0, repeat = 1, keep = 0, no_dlclose = 0;
    double stop = 1.0, h = 1e-3;
    memset(fmus, 0, sizeof fmus);

    for (int i = 1; i < argc; i++) {
        const char *o = argv[i];
        char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(o, "-k")) { keep = 1; continue; }
        if (!strcmp(o, "-K")) { no_dlclose = 1; continue; }
        if (!v) { fprintf(stderr, "option %s needs a value\n", o); return 64; }
        i++;
        if (!strcmp(o, "-f") && nf < MAX_FMUS) parse_fmu(v, &fmus[nf++]);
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
        for (int k = 1; k < repeat; k++) fmus[i].freeInstance(instantiate(&fmus[i], k));
        fmus[i].c = instantiate(&fmus[i], repeat);
    }
    for (int i = 0; i < nf; i++) {
        Fmu *f = &fmus[i];
        if (!check(f->setupExperiment(f->c, fmi2False, 0.0, 0.0, fmi2True, stop),
                   "fmi2SetupExperiment", f)) return 2;
        for (int j = 0; j < ns; j++)
            if (sets[j].fmu == i &&
                !check(f->setReal(f->c, &sets[j].vr, 1, &sets[j].value), "fmi2SetReal", f))
                return 2;
        if (!check(f->enterInitializationMode(f->c), "fmi2EnterInitializationMode", f) ||
            !check(f->exitInitializationMode(f->c), "fmi2ExitInitializationMode", f)) return 2;
    }
    long steps = (long)(stop / h + 0.5);
    for (long k = 0; k < steps; k++) {
        double value[MAX_ITEMS];
        for (int j = 0; j < nl; j++) {  /* read every output first: Jacobi coupling */
            Fmu *src = &fmus[links[j].from];
            if (!check(src->getReal(src->c, &links[j].out, 1, &value[j]), "fmi2GetReal", src))
                return 2;
        }
        for (int j = 0; j < nl; j++) {
            Fmu *dst = &fmus[links[j].to];
            if (!check(dst->setReal(dst->c, &links[j].in, 1, &value[j]), "fmi2SetReal", dst))
                return 2;
        }
        for (int i = 0; i < nf; i++)
            if (!check(fmus[i].doStep(fmus[i].c, k * h, h, fmi2True), "fmi2DoStep", &fmus[i]))
                return 2;
    }
    for (int j = 0; j < no; j++) {
        Fmu *f = &fmus[outs[j].fmu];
        double value;
        if (!check(f->getReal(f->c, &outs[j].vr, 1, &value), "fmi2GetReal", f)) return 2;
        printf("OUT %d %u %.17g\n", outs[j].fmu, outs[j].vr, value);
    }
    for (int i = 0; i < nf; i++)
        if (!check(fmus[i].terminate(fmus[i].c), "fmi2Terminate", &fmus[i])) return 2;
    if (!keep) {
        for (int i = nf - 1; i >= 0; i--) {
            fmus[i].freeInstance(fmus[i].c);
            if (!no_dlclose) dlclose(fmus[i].lib);
        }
    }
    printf("DONE %ld steps\n", steps);
    fflush(stdout);
    return 0;
}
