/* Check suite: tools/io/outfile.h, the one way the tools write files
 * (docs/bad-inputs.md, "Outputs"): a temporary next to the path, renamed
 * over it at the commit; directories and devices refused; an old file kept
 * after a discard, a write error or a stop signal. */
#include <check.h>
#include <dirent.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "io/outfile.h"
#include "test_io_util.h"

/* A fresh folder $FM_TMP/outfile_<name>, its path in dir. */
static void fresh_dir(const char *name, char *dir, size_t n)
{
    char cmd[1200];
    snprintf(dir, n, "%s", io_tmp_path("outfile_", name));
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s'", dir, dir);
    ck_assert_int_eq(system(cmd), 0);
}

/* Entries of dir other than . and .. */
static int n_entries(const char *dir)
{
    DIR *d = opendir(dir);
    ck_assert_ptr_nonnull(d);
    int n = 0;
    for (struct dirent *e; (e = readdir(d));)
        n += strcmp(e->d_name, ".") && strcmp(e->d_name, "..");
    closedir(d);
    return n;
}

static char *text_of(const char *path)
{
    static char buf[256];
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    buf[n] = 0;
    fclose(f);
    return buf;
}

START_TEST(test_commit_replaces_discard_keeps)
{
    char dir[600], path[700], err[512];
    fresh_dir("commit", dir, sizeof dir);
    snprintf(path, sizeof path, "%s/out.txt", dir);
    /* A new file appears only at the commit, with the umask's mode. */
    fmio_out *o;
    ck_assert_int_eq(fmio_out_open(path, 0, &o, err, sizeof err), FM_OK);
    fputs("one\n", fmio_out_file(o));
    ck_assert_ptr_null(text_of(path));
    ck_assert_int_eq(n_entries(dir), 1); /* the temporary */
    ck_assert_int_eq(fmio_out_is_stdout(o), 0);
    ck_assert_str_eq(fmio_out_path(o), path);
    ck_assert_int_eq(fmio_out_commit(o, err, sizeof err), FM_OK);
    ck_assert_str_eq(text_of(path), "one\n");
    ck_assert_int_eq(n_entries(dir), 1);
    mode_t mask = umask(0);
    umask(mask);
    struct stat sb;
    ck_assert_int_eq(stat(path, &sb), 0);
    ck_assert_int_eq(sb.st_mode & 0777, 0666 & ~mask);
    /* A discard leaves the old file and no temporary. */
    ck_assert_int_eq(fmio_out_open(path, 0, &o, err, sizeof err), FM_OK);
    fputs("two\n", fmio_out_file(o));
    fmio_out_discard(o);
    ck_assert_str_eq(text_of(path), "one\n");
    ck_assert_int_eq(n_entries(dir), 1);
    /* A commit over an existing file keeps its mode. */
    ck_assert_int_eq(chmod(path, 0640), 0);
    ck_assert_int_eq(fmio_out_open(path, 0, &o, err, sizeof err), FM_OK);
    fputs("three\n", fmio_out_file(o));
    ck_assert_int_eq(fmio_out_commit(o, err, sizeof err), FM_OK);
    ck_assert_str_eq(text_of(path), "three\n");
    ck_assert_int_eq(stat(path, &sb), 0);
    ck_assert_int_eq(sb.st_mode & 0777, 0640);
    fmio_out_discard(NULL);
    ck_assert_int_eq(fmio_out_commit(NULL, err, sizeof err), FM_OK);
}
END_TEST

START_TEST(test_unique_temporaries)
{
    /* Two runs writing one path at once do not share a temporary. */
    char dir[600], path[700], err[512];
    fresh_dir("unique", dir, sizeof dir);
    snprintf(path, sizeof path, "%s/m.bin", dir);
    fmio_out *a, *b;
    ck_assert_int_eq(fmio_out_open(path, 0, &a, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_out_open(path, 0, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(n_entries(dir), 2);
    fputs("a\n", fmio_out_file(a));
    fputs("b\n", fmio_out_file(b));
    ck_assert_int_eq(fmio_out_commit(a, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_out_commit(b, err, sizeof err), FM_OK);
    ck_assert_str_eq(text_of(path), "b\n");
    ck_assert_int_eq(n_entries(dir), 1);
}
END_TEST

START_TEST(test_refuses_what_is_not_a_file)
{
    char dir[600], path[700], err[512];
    fresh_dir("refuse", dir, sizeof dir);
    fmio_out *o = (fmio_out *)1;
    /* A directory. */
    ck_assert_int_eq(fmio_out_open(dir, 0, &o, err, sizeof err), FM_E_ARG);
    ck_assert_ptr_null(o);
    ck_assert_msg(strstr(err, dir) && strstr(err, "is a directory"), "%s", err);
    /* Devices stay devices (rename would replace the node, even as root). */
    const char *dev[2] = {"/dev/full", "/dev/null"};
    for (int i = 0; i < 2; i++) {
        ck_assert_int_eq(fmio_out_open(dev[i], 0, &o, err, sizeof err), FM_E_ARG);
        ck_assert_msg(strstr(err, dev[i]) && strstr(err, "not a regular file"), "%s", err);
        ck_assert_int_eq(fmio_out_check(dev[i], FMIO_OUT_STDOUT, err, sizeof err), FM_E_ARG);
        struct stat sb;
        ck_assert_int_eq(stat(dev[i], &sb), 0);
        ck_assert(S_ISCHR(sb.st_mode));
    }
    /* A missing folder, a folder where nothing can be created (/proc, even
     * as root), an empty name. */
    snprintf(path, sizeof path, "%s/no/such/x.csv", dir);
    ck_assert_int_eq(fmio_out_open(path, 0, &o, err, sizeof err), FM_E_IO);
    ck_assert_msg(strstr(err, "x.csv") && strstr(err, "does not exist"), "%s", err);
    ck_assert_int_eq(fmio_out_check("/proc/fm_out.csv", 0, err, sizeof err), FM_E_IO);
    ck_assert_msg(strstr(err, "/proc/fm_out.csv: cannot write in the folder /proc"), "%s", err);
    ck_assert_int_eq(fmio_out_check("", 0, err, sizeof err), FM_E_ARG);
    ck_assert_int_eq(fmio_out_check(NULL, 0, err, sizeof err), FM_E_ARG);
    /* A dangling link, a link to a directory. */
    snprintf(path, sizeof path, "%s/dangling", dir);
    ck_assert_int_eq(symlink("/nonexistent/target", path), 0);
    ck_assert_int_eq(fmio_out_check(path, 0, err, sizeof err), FM_E_IO);
    ck_assert_msg(strstr(err, "a symbolic link to nothing"), "%s", err);
    snprintf(path, sizeof path, "%s/to_dir", dir);
    ck_assert_int_eq(symlink(".", path), 0); /* its own folder */
    ck_assert_int_eq(fmio_out_check(path, 0, err, sizeof err), FM_E_ARG);
    /* A read-only file (root may write anything: only checked as a user). */
    if (geteuid() != 0) {
        snprintf(path, sizeof path, "%s/ro.txt", dir);
        io_write_text(path, "ro\n");
        ck_assert_int_eq(chmod(path, 0444), 0);
        ck_assert_int_eq(fmio_out_check(path, 0, err, sizeof err), FM_E_IO);
        ck_assert_str_eq(text_of(path), "ro\n");
    }
    /* The checks created nothing. */
    ck_assert_int_eq(n_entries(dir), 2);
}
END_TEST

START_TEST(test_check_probes_without_writing)
{
    char dir[600], path[700], err[512];
    fresh_dir("check", dir, sizeof dir);
    snprintf(path, sizeof path, "%s/keep.csv", dir);
    ck_assert_int_eq(fmio_out_check(path, 0, err, sizeof err), FM_OK);
    ck_assert_int_eq(n_entries(dir), 0);
    io_write_text(path, "precious\n");
    ck_assert_int_eq(fmio_out_check(path, 0, err, sizeof err), FM_OK);
    ck_assert_str_eq(text_of(path), "precious\n");
    ck_assert_int_eq(n_entries(dir), 1);
    /* "-" is stdout only when allowed. */
    ck_assert_int_eq(fmio_out_check("-", FMIO_OUT_STDOUT, err, sizeof err), FM_OK);
    fmio_out *o;
    ck_assert_int_eq(fmio_out_open("-", FMIO_OUT_STDOUT, &o, err, sizeof err), FM_OK);
    ck_assert_ptr_eq(fmio_out_file(o), stdout);
    ck_assert_int_eq(fmio_out_is_stdout(o), 1);
    ck_assert_int_eq(fmio_out_commit(o, err, sizeof err), FM_OK);
}
END_TEST

START_TEST(test_link_target_replaced)
{
    /* A link to a regular file: the file is replaced, the link kept. */
    char dir[600], target[700], link[700], err[512];
    fresh_dir("link", dir, sizeof dir);
    snprintf(target, sizeof target, "%s/real.csv", dir);
    snprintf(link, sizeof link, "%s/link.csv", dir);
    io_write_text(target, "old\n");
    ck_assert_int_eq(symlink("real.csv", link), 0);
    fmio_out *o;
    ck_assert_int_eq(fmio_out_open(link, 0, &o, err, sizeof err), FM_OK);
    fputs("new\n", fmio_out_file(o));
    ck_assert_int_eq(fmio_out_commit(o, err, sizeof err), FM_OK);
    struct stat sb;
    ck_assert_int_eq(lstat(link, &sb), 0);
    ck_assert(S_ISLNK(sb.st_mode));
    ck_assert_str_eq(text_of(target), "new\n");
    ck_assert_int_eq(n_entries(dir), 2);
}
END_TEST

START_TEST(test_write_error_keeps_old)
{
    /* A write that fails (a file size limit in a child: EFBIG, like a full
     * disk) is reported at the commit, and the old file is kept. */
    char dir[600], path[700];
    fresh_dir("werr", dir, sizeof dir);
    snprintf(path, sizeof path, "%s/big.bin", dir);
    io_write_text(path, "old\n");
    pid_t pid = fork();
    ck_assert_int_ge(pid, 0);
    if (pid == 0) {
        signal(SIGXFSZ, SIG_IGN);
        struct rlimit rl = {4096, 4096};
        setrlimit(RLIMIT_FSIZE, &rl);
        char err[512];
        fmio_out *o;
        if (fmio_out_open(path, 0, &o, err, sizeof err) != FM_OK)
            _exit(3);
        static char block[65536];
        fwrite(block, 1, sizeof block, fmio_out_file(o));
        fm_status st = fmio_out_commit(o, err, sizeof err);
        _exit(st == FM_E_IO && strstr(err, "big.bin: write error") ? 0 : 4);
    }
    int status;
    ck_assert_int_eq(waitpid(pid, &status, 0), pid);
    ck_assert(WIFEXITED(status));
    ck_assert_int_eq(WEXITSTATUS(status), 0);
    ck_assert_str_eq(text_of(path), "old\n");
    ck_assert_int_eq(n_entries(dir), 1);
}
END_TEST

START_TEST(test_signal_removes_temporaries)
{
    /* SIGINT in the middle of writing: the temporaries are gone, the old
     * file is kept, and the process dies of the signal. */
    char dir[600], path[700], path2[700];
    fresh_dir("sig", dir, sizeof dir);
    snprintf(path, sizeof path, "%s/model.bin", dir);
    snprintf(path2, sizeof path2, "%s/new.csv", dir);
    io_write_text(path, "old model\n");
    pid_t pid = fork();
    ck_assert_int_ge(pid, 0);
    if (pid == 0) {
        char err[512];
        fmio_out *a, *b;
        fmio_out_remove_on_signal();
        if (fmio_out_open(path, 0, &a, err, sizeof err) ||
            fmio_out_open(path2, 0, &b, err, sizeof err))
            _exit(3);
        fputs("half a model", fmio_out_file(a));
        fflush(fmio_out_file(a));
        raise(SIGINT);
        _exit(4); /* not reached */
    }
    int status;
    ck_assert_int_eq(waitpid(pid, &status, 0), pid);
    ck_assert_msg(WIFSIGNALED(status) && WTERMSIG(status) == SIGINT, "status %d", status);
    ck_assert_str_eq(text_of(path), "old model\n");
    ck_assert_ptr_null(text_of(path2));
    ck_assert_int_eq(n_entries(dir), 1);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("io_outfile");
    TCase *tc = tcase_create("outfile");
    tcase_add_test(tc, test_commit_replaces_discard_keeps);
    tcase_add_test(tc, test_unique_temporaries);
    tcase_add_test(tc, test_refuses_what_is_not_a_file);
    tcase_add_test(tc, test_check_probes_without_writing);
    tcase_add_test(tc, test_link_target_replaced);
    tcase_add_test(tc, test_write_error_keeps_old);
    tcase_add_test(tc, test_signal_removes_temporaries);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
