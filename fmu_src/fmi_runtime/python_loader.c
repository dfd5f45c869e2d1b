/*
 * Finding, loading and starting a Python for the FMI runtime (README.md).
 *
 * In a Python host (fmpy, a Python master) the process already runs an
 * interpreter and the runtime uses it. In any other host it tries, in order,
 *
 *   1. $MASTSWAY_FMU_PYTHON,
 *   2. the environment recorded at build time (resources/mastsway_python.txt),
 *   3. the first python3 on PATH,
 *
 * and takes the first that is CPython 3.10 or newer with numpy and scipy
 * and a shared libpython. Each candidate is probed by running it with a
 * short script (PROBE_SCRIPT) that reports its version, its libpython and
 * whether numpy and scipy import. The chosen one's libpython is loaded with
 * dlopen(RTLD_GLOBAL), so that extension modules (numpy, scipy) find the C
 * API, the API is resolved with dlsym (python_api.h), and the interpreter is
 * started with the candidate as program name, so that a virtual
 * environment's pyvenv.cfg brings its site-packages. Every candidate tried
 * and why it was refused goes into the report.
 */
#define MASTSWAY_PYTHON_LOADER
#include "python_api.h"

#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

extern char **environ;

MastswayPythonApi mastsway_py;

#define MIN_MINOR 10              /* oldest CPython 3.x accepted */
#define PROBE_TIMEOUT_MS 120000   /* a probe imports numpy and scipy: well under a second */
#define PROBE_OUTPUT 8192

/* ---- report text -------------------------------------------------------- */
typedef struct {
    char *buf;
    size_t size;
    size_t len;
} Report;

static void report_add(Report *r, const char *fmt, ...) {
    if (r->size == 0 || r->len + 1 >= r->size) return;
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(r->buf + r->len, r->size - r->len, fmt, ap);
    va_end(ap);
    if (n < 0) return;
    r->len += (size_t)n;
    if (r->len >= r->size) r->len = r->size - 1;
}

/* ---- API resolution ----------------------------------------------------- */
/* Fill mastsway_py from `handle` (RTLD_DEFAULT: the process's global scope).
 * Returns NULL, or the first symbol that is missing (table unchanged). */
static const char *resolve_api(void *handle) {
    MastswayPythonApi api;
    void *p;
#define RESOLVE_FUNCTION(ret, name, params)                                                   \
    p = dlsym(handle, #name);                                                                 \
    if (p == NULL) return #name;                                                              \
    memcpy(&api.name, &p, sizeof p);
#define RESOLVE_OBJECT(name)                                                                  \
    p = dlsym(handle, #name);                                                                 \
    if (p == NULL) return #name;                                                              \
    api.name = (PyObject *)p;
    MASTSWAY_PY_FUNCTIONS(RESOLVE_FUNCTION)
    MASTSWAY_PY_OBJECTS(RESOLVE_OBJECT)
#undef RESOLVE_FUNCTION
#undef RESOLVE_OBJECT
    mastsway_py = api;
    return NULL;
}

/* ---- probing a candidate ------------------------------------------------ */
static const char PROBE_SCRIPT[] =
    "import os, platform, sys, sysconfig\n"
    "print('version=%d.%d.%d' % tuple(sys.version_info[:3]))\n"
    "print('implementation=' + platform.python_implementation().lower())\n"
    "print('executable=' + sys.executable)\n"
    "v = sysconfig.get_config_var\n"
    "libdir = v('LIBDIR') or ''\n"
    "dirs = [libdir, os.path.join(libdir, v('MULTIARCH') or ''),\n"
    "        os.path.join(getattr(sys, 'base_prefix', sys.prefix), 'lib')]\n"
    "names = [n for n in (v('INSTSONAME'), v('LDLIBRARY')) if n and '.so' in n]\n"
    "found = [os.path.join(d, n) for n in names for d in dirs\n"
    "         if d and os.path.isfile(os.path.join(d, n))]\n"
    "print('libpython=' + (found[0] if found else ''))\n"
    "for m in ('numpy', 'scipy'):\n"
    "    try:\n"
    "        __import__(m)\n"
    "        print(m + '=ok')\n"
    "    except Exception as e:\n"
    "        print(m + '=' + (type(e).__name__ + ': ' + str(e)).splitlines()[0])\n";

typedef struct {
    int major, minor, micro;
    char implementation[64];
    char executable[PATH_MAX];
    char libpython[PATH_MAX];
    char numpy[256];
    char scipy[256];
    char last_line[256]; /* for a probe that failed */
} Probe;

static void copy_field(char *dst, size_t n, const char *src) {
    snprintf(dst, n, "%s", src);
}

static void parse_probe(char *out, Probe *p) {
    for (char *line = strtok(out, "\n"); line != NULL; line = strtok(NULL, "\n")) {
        if (strncmp(line, "version=", 8) == 0) {
            sscanf(line + 8, "%d.%d.%d", &p->major, &p->minor, &p->micro);
        } else if (strncmp(line, "implementation=", 15) == 0) {
            copy_field(p->implementation, sizeof p->implementation, line + 15);
        } else if (strncmp(line, "executable=", 11) == 0) {
            copy_field(p->executable, sizeof p->executable, line + 11);
        } else if (strncmp(line, "libpython=", 10) == 0) {
            copy_field(p->libpython, sizeof p->libpython, line + 10);
        } else if (strncmp(line, "numpy=", 6) == 0) {
            copy_field(p->numpy, sizeof p->numpy, line + 6);
        } else if (strncmp(line, "scipy=", 6) == 0) {
            copy_field(p->scipy, sizeof p->scipy, line + 6);
        } else if (line[0] != '\0') {
            copy_field(p->last_line, sizeof p->last_line, line);
        }
    }
}

static long elapsed_ms(const struct timespec *t0) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (long)(t.tv_sec - t0->tv_sec) * 1000 + (t.tv_nsec - t0->tv_nsec) / 1000000;
}

/* Run `exe -c PROBE_SCRIPT` and parse what it prints. Returns 0 if it ran to
 * the end, else writes why not to `why`. */
static int run_probe(const char *exe, Probe *p, char *why, size_t n_why) {
    memset(p, 0, sizeof *p);
    int fds[2];
    if (pipe2(fds, O_CLOEXEC) != 0) {
        snprintf(why, n_why, "cannot create a pipe (%s)", strerror(errno));
        return -1;
    }
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 1);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 2);
    char *argv[] = {(char *)exe, "-c", (char *)PROBE_SCRIPT, NULL};
    pid_t pid;
    int rc = posix_spawn(&pid, exe, &actions, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    close(fds[1]);
    if (rc != 0) {
        close(fds[0]);
        snprintf(why, n_why, "cannot be run (%s)", strerror(rc));
        return -1;
    }
    char out[PROBE_OUTPUT];
    size_t len = 0;
    int timed_out = 0;
    struct timespec t0;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (;;) {
        long left = PROBE_TIMEOUT_MS - elapsed_ms(&t0);
        if (left <= 0) {
            timed_out = 1;
            break;
        }
        struct pollfd pfd = {fds[0], POLLIN, 0};
        int ready = poll(&pfd, 1, (int)left);
        if (ready < 0 && errno == EINTR) continue;
        if (ready <= 0) continue;
        char chunk[1024];
        ssize_t got = read(fds[0], chunk, sizeof chunk);
        if (got < 0 && errno == EINTR) continue;
        if (got <= 0) break; /* end of output */
        size_t keep = (size_t)got < sizeof out - 1 - len ? (size_t)got : sizeof out - 1 - len;
        memcpy(out + len, chunk, keep);
        len += keep;
    }
    close(fds[0]);
    out[len] = '\0';
    if (timed_out) kill(pid, SIGKILL);
    int status = 0;
    pid_t waited;
    do {
        waited = waitpid(pid, &status, 0);
    } while (waited < 0 && errno == EINTR);
    parse_probe(out, p);
    if (timed_out) {
        snprintf(why, n_why, "its probe did not finish in %d s", PROBE_TIMEOUT_MS / 1000);
        return -1;
    }
    /* waitpid fails (ECHILD) in a host that ignores SIGCHLD: judge by the output. */
    int failed = waited == pid && !(WIFEXITED(status) && WEXITSTATUS(status) == 0);
    if (failed || p->major == 0 || p->scipy[0] == '\0') {
        snprintf(why, n_why, "its probe failed (%s%d): %s",
                 waited == pid && WIFSIGNALED(status) ? "signal " : "exit status ",
                 waited == pid ? (WIFSIGNALED(status) ? WTERMSIG(status) : WEXITSTATUS(status))
                               : -1,
                 p->last_line[0] ? p->last_line : "no output");
        return -1;
    }
    return 0;
}

/* ---- starting a candidate ----------------------------------------------- */
/* Refusal reasons from a probe, "; "-separated; empty if the candidate fits.
 * `required` is "X.Y" when the process already holds a libpython X.Y. */
static void judge(const Probe *p, const char *required, char *why, size_t n_why) {
    Report r = {why, n_why, 0};
    why[0] = '\0';
    const char *sep = "";
    if (strcmp(p->implementation, "cpython") != 0) {
        report_add(&r, "%s%s is not CPython", sep, p->implementation);
        sep = "; ";
    }
    if (p->major != 3 || p->minor < MIN_MINOR) {
        report_add(&r, "%sPython %d.%d.%d is older than 3.%d", sep, p->major, p->minor, p->micro,
                   MIN_MINOR);
        sep = "; ";
    }
    if (required != NULL) {
        char version[32];
        snprintf(version, sizeof version, "%d.%d", p->major, p->minor);
        if (strcmp(version, required) != 0) {
            report_add(&r, "%sthe process already holds libpython %s, this is Python %s", sep,
                       required, version);
            sep = "; ";
        }
    }
    if (strcmp(p->numpy, "ok") != 0) {
        report_add(&r, "%sno numpy (%s)", sep, p->numpy);
        sep = "; ";
    }
    if (strcmp(p->scipy, "ok") != 0) {
        report_add(&r, "%sno scipy (%s)", sep, p->scipy);
        sep = "; ";
    }
    if (p->libpython[0] == '\0') {
        report_add(&r, "%sno shared libpython (a static build)", sep);
    }
}

/* Load the candidate's libpython and start the interpreter. */
static int start_interpreter(const Probe *p, char *why, size_t n_why) {
    void *lib = dlopen(p->libpython, RTLD_NOW | RTLD_GLOBAL);
    if (lib == NULL) {
        snprintf(why, n_why, "cannot load %s (%s)", p->libpython, dlerror());
        return -1;
    }
    const char *missing = resolve_api(lib);
    if (missing != NULL) {
        snprintf(why, n_why, "%s has no %s", p->libpython, missing);
        dlclose(lib); /* not started: safe to unload */
        return -1;
    }
    if (mastsway_py.Py_IsInitialized()) return 0; /* that libpython runs already */
    /* Kept for the interpreter's lifetime, as Py_SetProgramName requires. */
    static wchar_t *program = NULL;
    program = mastsway_py.Py_DecodeLocale(p->executable, NULL);
    if (program == NULL) {
        snprintf(why, n_why, "cannot decode its path '%s'", p->executable);
        return -1;
    }
    mastsway_py.Py_SetProgramName(program);
    mastsway_py.Py_InitializeEx(0); /* 0: the host owns the signals */
    if (!mastsway_py.Py_IsInitialized()) {
        snprintf(why, n_why, "Python did not start");
        return -1;
    }
    mastsway_py.PyEval_SaveThread(); /* release the GIL; every call takes it with PyGILState */
    return 0;
}

/* Try one candidate. Returns 1 if it now runs; else adds why to `tried`. */
static int try_candidate(int index, const char *label, const char *exe, const char *required,
                         Report *tried, Report *chosen, int *refused) {
    char why[1024] = "";
    Probe p;
    if (access(exe, X_OK) != 0) {
        snprintf(why, sizeof why, "does not exist or is not executable");
    } else if (run_probe(exe, &p, why, sizeof why) == 0) {
        judge(&p, required, why, sizeof why);
        if (why[0] == '\0' && start_interpreter(&p, why, sizeof why) == 0) {
            report_add(chosen, "Python %d.%d.%d (%s, %s) from %s", p.major, p.minor, p.micro,
                       p.executable, p.libpython, label);
            return 1;
        }
    }
    report_add(tried, " [%d] %s '%s': %s;", index, label, exe, why);
    (*refused)++;
    return 0;
}

static char *read_recorded(const char *resources) {
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/mastsway_python.txt", resources);
    FILE *f = fopen(path, "r");
    if (f == NULL) return NULL;
    char buf[PATH_MAX];
    char *line = fgets(buf, sizeof buf, f);
    fclose(f);
    if (line == NULL) return NULL;
    buf[strcspn(buf, "\r\n")] = '\0';
    return buf[0] ? strdup(buf) : NULL;
}

/* The first executable `python3` on PATH (as a shell would run it), or NULL. */
static char *python3_on_path(void) {
    const char *path = getenv("PATH");
    if (path == NULL) return NULL;
    const char *start = path;
    for (;;) {
        const char *end = strchr(start, ':');
        size_t n = end ? (size_t)(end - start) : strlen(start);
        char candidate[PATH_MAX];
        if (n == 0) {
            snprintf(candidate, sizeof candidate, "./python3");
        } else {
            snprintf(candidate, sizeof candidate, "%.*s/python3", (int)n, start);
        }
        struct stat st;
        if (stat(candidate, &st) == 0 && S_ISREG(st.st_mode) && access(candidate, X_OK) == 0) {
            return strdup(candidate);
        }
        if (end == NULL) return NULL;
        start = end + 1;
    }
}

/* The libpython version ("X.Y") if the process holds one not yet started. */
static int in_process_python(char *required, size_t n_required) {
    void *is_initialized = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_initialized == NULL) return 0;
    int (*initialized)(void);
    memcpy(&initialized, &is_initialized, sizeof initialized);
    if (initialized()) return 1;
    void *get_version = dlsym(RTLD_DEFAULT, "Py_GetVersion");
    if (get_version != NULL) {
        const char *(*version)(void);
        memcpy(&version, &get_version, sizeof version);
        int major = 0, minor = 0;
        if (sscanf(version(), "%d.%d", &major, &minor) == 2) {
            snprintf(required, n_required, "%d.%d", major, minor);
        }
    }
    return 0;
}

int mastsway_python_start(const char *resources, char *report, size_t n_report,
                          int *refused_any) {
    Report out = {report, n_report, 0};
    if (n_report) report[0] = '\0';
    *refused_any = 0;
    char required[16] = "";
    if (in_process_python(required, sizeof required)) {
        /* A Python host: use its interpreter, whose symbols are global already. */
        const char *missing = resolve_api(RTLD_DEFAULT);
        if (missing != NULL) {
            report_add(&out, "the host's Python has no %s", missing);
            return -1;
        }
        report_add(&out, "the host's Python %.40s", mastsway_py.Py_GetVersion());
        return 0;
    }
    const char *need = required[0] ? required : NULL;
    char tried_buf[3072];
    char chosen_buf[1024];
    Report tried = {tried_buf, sizeof tried_buf, 0};
    Report chosen = {chosen_buf, sizeof chosen_buf, 0};
    tried_buf[0] = chosen_buf[0] = '\0';
    int started = 0;
    int refused = 0; /* candidates that were there and unfit ("not set" is none) */

    const char *env = getenv("MASTSWAY_FMU_PYTHON");
    if (env == NULL || env[0] == '\0') {
        report_add(&tried, " [1] MASTSWAY_FMU_PYTHON: not set;");
    } else {
        started = try_candidate(1, "MASTSWAY_FMU_PYTHON", env, need, &tried, &chosen,
                                    &refused);
    }
    if (!started) {
        char *recorded = read_recorded(resources);
        if (recorded == NULL) {
            report_add(&tried, " [2] recorded environment: no resources/mastsway_python.txt;");
        } else {
            started = try_candidate(2, "the recorded environment (resources/mastsway_python.txt)",
                                    recorded, need, &tried, &chosen,
                                    &refused);
            free(recorded);
        }
    }
    if (!started) {
        char *python3 = python3_on_path();
        if (python3 == NULL) {
            const char *path = getenv("PATH");
            report_add(&tried, " [3] python3 on PATH: none on PATH '%s';", path ? path : "");
        } else {
            started = try_candidate(3, "python3 on PATH", python3, need, &tried, &chosen,
                                    &refused);
            free(python3);
        }
    }
    if (tried.len > 0 && tried_buf[tried.len - 1] == ';') tried_buf[--tried.len] = '\0';
    if (started) {
        report_add(&out, "started %s", chosen_buf);
        *refused_any = refused > 0;
        if (*refused_any) report_add(&out, "; refused before it:%s", tried_buf);
        return 0;
    }
    report_add(&out, "no usable Python (CPython 3.%d or newer with numpy, scipy and a shared "
                     "libpython); tried:%s. Set MASTSWAY_FMU_PYTHON to such a python",
               MIN_MINOR, tried_buf);
    return -1;
}
