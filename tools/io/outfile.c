/* outfile.c - outputs written to a temporary and renamed (see outfile.h). */
#include "outfile.h"

#include <errno.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "io_internal.h"

struct fmio_out {
    FILE *f;
    char *path;   /* as given */
    char *target; /* what the rename replaces (a link's target) */
    char *tmp;    /* NULL for stdout */
    int slot;     /* in g_pending, -1 when not registered */
};

/* ---- temporaries a stop signal removes ---------------------------------- */

/* Fixed storage, so that the handler only reads memory that stays valid: a
 * slot's name is complete before used is set, and used is cleared before the
 * name is reused. Claims take a mutex (fmsynth saves from worker threads);
 * the handler takes none. A run with more open outputs than slots still
 * works, only those beyond are not removed on a signal. */
#define FMIO_OUT_SLOTS 32
static struct {
    volatile sig_atomic_t used;
    char name[PATH_MAX];
} g_pending[FMIO_OUT_SLOTS];
static pthread_mutex_t g_pending_mu = PTHREAD_MUTEX_INITIALIZER;

static int pending_add(const char *name)
{
    size_t n = strlen(name);
    if (n >= PATH_MAX)
        return -1;
    int slot = -1;
    pthread_mutex_lock(&g_pending_mu);
    for (int i = 0; i < FMIO_OUT_SLOTS && slot < 0; i++)
        if (!g_pending[i].used) {
            memcpy(g_pending[i].name, name, n + 1);
            g_pending[i].used = 1;
            slot = i;
        }
    pthread_mutex_unlock(&g_pending_mu);
    return slot;
}

static void pending_drop(int slot)
{
    if (slot >= 0)
        g_pending[slot].used = 0;
}

static void on_stop_signal(int sig)
{
    for (int i = 0; i < FMIO_OUT_SLOTS; i++)
        if (g_pending[i].used)
            unlink(g_pending[i].name);
    /* SA_RESETHAND restored the default action: die of the signal, so the
     * parent sees it (a shell's ^C, a test's kill). */
    raise(sig);
}

void fmio_out_remove_on_signal(void)
{
    static const int sigs[] = {SIGINT, SIGTERM, SIGHUP};
    for (size_t i = 0; i < sizeof sigs / sizeof sigs[0]; i++) {
        struct sigaction old, sa;
        if (sigaction(sigs[i], NULL, &old) != 0 || old.sa_handler == SIG_IGN)
            continue; /* nohup's SIGHUP stays ignored */
        memset(&sa, 0, sizeof sa);
        sa.sa_handler = on_stop_signal;
        sa.sa_flags = SA_RESETHAND;
        sigemptyset(&sa.sa_mask);
        sigaction(sigs[i], &sa, NULL);
    }
}

/* The process's umask, read once: umask() can only be read by setting it,
 * and fmsynth opens outputs from several threads at once. */
static pthread_once_t g_umask_once = PTHREAD_ONCE_INIT;
static mode_t g_umask;

static void read_umask(void)
{
    g_umask = umask(0);
    umask(g_umask);
}

/* ---- checks -------------------------------------------------------------- */

/* The folder part of path ("." when none), malloc'd. */
static char *dir_of(const char *path)
{
    const char *slash = strrchr(path, '/');
    if (!slash)
        return fmio__strdup(".");
    size_t n = slash == path ? 1 : (size_t)(slash - path);
    char *d = malloc(n + 1);
    if (d) {
        memcpy(d, path, n);
        d[n] = '\0';
    }
    return d;
}

/* Checks path and finds what a rename must replace: *target (malloc'd) and,
 * when it exists, its mode in *mode (else *exists 0). */
static fm_status check_target(const char *path, char **target, int *exists, mode_t *mode,
                              char *err, size_t err_size)
{
    struct stat sb;
    *target = NULL;
    *exists = 0;
    if (!path || !*path)
        return fmio__err(FM_E_ARG, err, err_size, "no output file name given");
    int found = lstat(path, &sb) == 0;
    if (found && S_ISLNK(sb.st_mode)) {
        /* Follow a link to a regular file: replace the file, keep the link. */
        if (stat(path, &sb) != 0)
            return fmio__err(FM_E_IO, err, err_size,
                             "%s: a symbolic link to nothing (%s): refusing to write it", path,
                             strerror(errno));
        if (!S_ISREG(sb.st_mode))
            return fmio__err(FM_E_ARG, err, err_size,
                             "%s: links to something that is not a regular file: refusing to "
                             "write it",
                             path);
        *target = realpath(path, NULL);
        if (!*target)
            return fmio__err(FM_E_IO, err, err_size, "%s: cannot resolve the link: %s", path,
                             strerror(errno));
    } else if (found) {
        if (S_ISDIR(sb.st_mode))
            return fmio__err(FM_E_ARG, err, err_size,
                             "%s: is a directory; give a file name for the output", path);
        if (!S_ISREG(sb.st_mode))
            return fmio__err(FM_E_ARG, err, err_size,
                             "%s: not a regular file (a device, pipe or socket): refusing to "
                             "write it",
                             path);
        *target = fmio__strdup(path);
    } else if (errno == ENOENT) {
        *target = fmio__strdup(path);
    } else {
        return fmio__err(FM_E_IO, err, err_size, "%s: cannot write: %s", path, strerror(errno));
    }
    if (!*target)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    if (stat(*target, &sb) == 0) {
        if (access(*target, W_OK) != 0) {
            fm_status st = fmio__err(FM_E_IO, err, err_size, "%s: cannot write: %s", path,
                                     strerror(errno));
            free(*target);
            *target = NULL;
            return st;
        }
        *exists = 1;
        *mode = sb.st_mode & 07777;
    }
    return FM_OK;
}

/* Creates target's temporary ("TARGET.tmpXXXXXX") and opens it; *tmp is
 * malloc'd. FM_OK, or an error naming path and the folder. */
static fm_status make_temp(const char *path, const char *target, char **tmp, FILE **f,
                           char *err, size_t err_size)
{
    size_t n = strlen(target);
    *tmp = malloc(n + sizeof ".tmpXXXXXX");
    *f = NULL;
    if (!*tmp)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    memcpy(*tmp, target, n);
    memcpy(*tmp + n, ".tmpXXXXXX", sizeof ".tmpXXXXXX");
    int fd = mkstemp(*tmp);
    if (fd < 0 || !(*f = fdopen(fd, "wb"))) {
        int e = errno;
        char *dir = dir_of(target);
        struct stat sb;
        fm_status st;
        if (dir && stat(dir, &sb) != 0)
            st = fmio__err(FM_E_IO, err, err_size, "%s: cannot write: the folder %s does not "
                                                   "exist",
                           path, dir);
        else if (dir && !S_ISDIR(sb.st_mode))
            st = fmio__err(FM_E_IO, err, err_size, "%s: cannot write: %s is not a folder", path,
                           dir);
        else
            st = fmio__err(FM_E_IO, err, err_size, "%s: cannot write in the folder %s: %s", path,
                           dir ? dir : "?", strerror(e));
        if (fd >= 0) {
            close(fd);
            unlink(*tmp);
        }
        free(dir);
        free(*tmp);
        *tmp = NULL;
        return st;
    }
    return FM_OK;
}

fm_status fmio_out_check(const char *path, unsigned flags, char *err, size_t err_size)
{
    if ((flags & FMIO_OUT_STDOUT) && path && !strcmp(path, "-"))
        return FM_OK;
    char *target, *tmp;
    int exists;
    mode_t mode;
    FILE *f;
    fm_status st = check_target(path, &target, &exists, &mode, err, err_size);
    if (st == FM_OK && (st = make_temp(path, target, &tmp, &f, err, err_size)) == FM_OK) {
        fclose(f);
        unlink(tmp);
        free(tmp);
    }
    free(target);
    return st;
}

fm_status fmio_out_open(const char *path, unsigned flags, fmio_out **out, char *err,
                        size_t err_size)
{
    *out = NULL;
    fmio_out *o = calloc(1, sizeof *o);
    if (!o || !(o->path = fmio__strdup(path ? path : ""))) {
        free(o);
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path ? path : "");
    }
    o->slot = -1;
    if ((flags & FMIO_OUT_STDOUT) && path && !strcmp(path, "-")) {
        o->f = stdout;
        *out = o;
        return FM_OK;
    }
    int exists;
    mode_t mode = 0;
    fm_status st = check_target(path, &o->target, &exists, &mode, err, err_size);
    if (st == FM_OK)
        st = make_temp(path, o->target, &o->tmp, &o->f, err, err_size);
    if (st != FM_OK) {
        free(o->target);
        free(o->path);
        free(o);
        return st;
    }
    o->slot = pending_add(o->tmp);
    if (!exists) {
        pthread_once(&g_umask_once, read_umask);
        mode = 0666 & ~g_umask;
    }
    fchmod(fileno(o->f), mode); /* mkstemp made it 0600 */
    *out = o;
    return FM_OK;
}

FILE *fmio_out_file(const fmio_out *o) { return o->f; }
const char *fmio_out_path(const fmio_out *o) { return o->path; }
int fmio_out_is_stdout(const fmio_out *o) { return o->tmp == NULL; }

static void out_free(fmio_out *o)
{
    free(o->tmp);
    free(o->target);
    free(o->path);
    free(o);
}

fm_status fmio_out_commit(fmio_out *o, char *err, size_t err_size)
{
    if (!o)
        return FM_OK;
    errno = 0;
    int bad = fflush(o->f) != 0 || ferror(o->f);
    int e = errno;
    fm_status st = FM_OK;
    if (o->tmp) {
        if (fclose(o->f) != 0 && !bad) {
            bad = 1;
            e = errno;
        }
        if (!bad && rename(o->tmp, o->target) != 0) {
            bad = 1;
            e = errno;
        }
        if (bad)
            unlink(o->tmp);
        pending_drop(o->slot);
    }
    if (bad)
        st = fmio__err(FM_E_IO, err, err_size, "%s: write error: %s", o->path,
                       e ? strerror(e) : "unknown");
    out_free(o);
    return st;
}

void fmio_out_discard(fmio_out *o)
{
    if (!o)
        return;
    if (o->tmp) {
        fclose(o->f);
        unlink(o->tmp);
        pending_drop(o->slot);
    } else {
        fflush(o->f);
    }
    out_free(o);
}
