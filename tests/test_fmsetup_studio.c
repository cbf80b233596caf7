/* Check suite: the safety rules of fmsetup studio (issue 15), with real
 * HTTP requests to the server on an ephemeral port (--port 0; the port and
 * the session token are read from its terminal output, as a user reads them).
 *
 * main() writes a small setup directory without GL: the procedural head as
 * face.fmf, one 64x48 gray shot with its .pts; beside it (outside DIR) a
 * secret file, the camera stand-in (a single image, which the studio plays
 * in a loop) and, inside DIR, a symbolic link to the secret.
 *  - paths: files in DIR are served; "..", encoded and double-encoded
 *    climbs, absolute paths, a link out of DIR and directories are not, and
 *    the secret never appears in an answer;
 *  - the token: every POST without it, or with a wrong one, is refused (403)
 *    and changes nothing; with it a capture and a .pts save happen; GET
 *    needs none and changes nothing; other methods 405; bodies are bounded;
 *  - loopback: by default the server answers on 127.0.0.1 and refuses
 *    127.0.0.2 (another loopback address: it is bound to 127.0.0.1 alone),
 *    and answers requests for loopback host names only (421 for another
 *    name: DNS rebinding);
 *    --listen 127.0.0.2 the other way round, without a warning; --listen
 *    0.0.0.0 warns and answers on both; a bad address is a usage error.
 * In a build without libmicrohttpd `fmsetup studio` exits 4 and the tests
 * say they are skipped. Writes only under $FM_TMP/fmsetup_studio. */
#include <arpa/inet.h>
#include <check.h>
#include <errno.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "check_main.h"
#include "face/face.h"
#include "face/procedural.h"
#include "io/image.h"
#include "io/pts.h"
#include "test_tool_util.h"

static char g_bin[256], g_tmp[256], g_dir[512], g_cam[512], g_secret[512];
static int g_ready, g_nl;
static char g_fixture_err[2200];
#define SECRET "the-secret-outside-DIR"

typedef struct server {
    pid_t pid;
    int port;
    char token[64];
    char out[600], err[600];
} server;

/* Starts fmsetup studio DIR with args (NULL-terminated list after DIR) and
 * waits for its address. 1 started, 0 exited (status in *rc). The child
 * dies with the test (PR_SET_PDEATHSIG), so a failed assertion leaves no
 * server behind. */
static int start(server *s, const char *tag, int *rc, const char *const *args)
{
    snprintf(s->out, sizeof s->out, "%s/%s.out", g_tmp, tag);
    snprintf(s->err, sizeof s->err, "%s/%s.err", g_tmp, tag);
    char exe[300];
    snprintf(exe, sizeof exe, "%s/fmsetup", g_bin);
    const char *argv[16] = {exe, "studio", g_dir};
    int n = 3;
    for (int i = 0; args && args[i] && n < 15; i++)
        argv[n++] = args[i];
    argv[n] = NULL;
    /* the outputs of an earlier server of the same tag must not be read as this one's */
    unlink(s->out);
    unlink(s->err);
    pid_t pid = fork();
    ck_assert_int_ge(pid, 0);
    if (pid == 0) {
        /* Check's handlers (which kill the test's process group) are not the server's */
        signal(SIGTERM, SIG_DFL);
        signal(SIGINT, SIG_DFL);
        prctl(PR_SET_PDEATHSIG, SIGTERM);
        if (!freopen(s->out, "w", stdout) || !freopen(s->err, "w", stderr))
            _exit(126);
        execv(exe, (char *const *)argv);
        _exit(127);
    }
    s->pid = pid;
    for (int t = 0; t < 200; t++) { /* up to 20 s on a loaded machine */
        char *o = tt_slurp(s->out);
        const char *p = o ? strstr(o, "open http://") : NULL;
        if (p && strchr(p, '\n')) {
            int ok = sscanf(p, "open http://%*[^:]:%d/#token=%63[0-9a-f]", &s->port, s->token);
            free(o);
            ck_assert_msg(ok == 2, "no address and token in %s", s->out);
            return 1;
        }
        free(o);
        int st;
        if (waitpid(pid, &st, WNOHANG) == pid) {
            *rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
            s->pid = 0;
            return 0;
        }
        usleep(100000);
    }
    ck_abort_msg("the studio printed no address in 20 s (%s)", s->out);
    return 0;
}

static void stop(server *s)
{
    if (s->pid <= 0)
        return;
    kill(s->pid, SIGTERM);
    int st = 0;
    waitpid(s->pid, &st, 0);
    s->pid = 0;
    ck_assert_msg(WIFEXITED(st) && WEXITSTATUS(st) == 0, "the studio did not stop cleanly (%d)", st);
}

/* In a build without the studio: 1 (and "skipped" on stderr). */
static int studio_missing(const char *test)
{
    server s;
    int rc = 0;
    static const char *const args[] = {"--port", "0", NULL};
    if (start(&s, "probe", &rc, args)) {
        stop(&s);
        return 0;
    }
    ck_assert_msg(rc == 4, "fmsetup studio exited %d", rc);
    fprintf(stderr, "  %s: skipped: fmsetup was built without its studio (libmicrohttpd)\n", test);
    return 1;
}

/* One HTTP/1.0 exchange with addr:port: the raw request (method and path
 * as they are, no normalization), optional headers and body. Returns the
 * status code, -1 when the connection is refused; the answer's body in
 * body (NUL-terminated, truncated to n). */
static int http(const char *addr, int port, const char *method, const char *path,
                const char *headers, const char *data, size_t data_len, char *body, size_t n)
{
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    ck_assert_int_ge(fd, 0);
    struct timeval tv = {10, 0};
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    struct sockaddr_in sa;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16_t)port);
    ck_assert_int_eq(inet_pton(AF_INET, addr, &sa.sin_addr), 1);
    if (connect(fd, (struct sockaddr *)&sa, sizeof sa) != 0) {
        int e = errno;
        close(fd);
        ck_assert_msg(e == ECONNREFUSED, "connect %s:%d: %s", addr, port, strerror(e));
        return -1;
    }
    char head[4096];
    char host[80] = "";
    if (!headers || !strstr(headers, "Host:")) /* a test's own Host replaces this one */
        snprintf(host, sizeof host, "Host: %s:%d\r\n", addr, port);
    int hn = snprintf(head, sizeof head, "%s %s HTTP/1.0\r\n%s%sContent-Length: %zu\r\n\r\n",
                      method, path, host, headers ? headers : "", data_len);
    ck_assert_int_eq(write(fd, head, (size_t)hn), hn);
    size_t off = 0;
    while (off < data_len) {
        ssize_t w = write(fd, data + off, data_len - off);
        if (w <= 0)
            break; /* the server may close early on a refused body */
        off += (size_t)w;
    }
    static char resp[1 << 20];
    size_t got = 0;
    ssize_t r;
    while (got < sizeof resp - 1 && (r = read(fd, resp + got, sizeof resp - 1 - got)) > 0)
        got += (size_t)r;
    close(fd);
    resp[got] = 0;
    int status = -2;
    ck_assert_msg(sscanf(resp, "HTTP/1.%*d %d", &status) == 1, "no HTTP answer to %s %s: '%.200s'",
                  method, path, resp);
    const char *b = strstr(resp, "\r\n\r\n");
    snprintf(body, n, "%s", b ? b + 4 : "");
    return status;
}

static int get(const server *s, const char *path, char *body, size_t n)
{
    return http("127.0.0.1", s->port, "GET", path, NULL, NULL, 0, body, n);
}

static int post(const server *s, const char *path, const char *token, const char *data,
                char *body, size_t n)
{
    char h[200] = "";
    if (token)
        snprintf(h, sizeof h, "X-Studio-Token: %s\r\n", token);
    return http("127.0.0.1", s->port, "POST", path, h, data, data ? strlen(data) : 0, body, n);
}

#define NEED_FIXTURE() ck_assert_msg(g_ready, "fixture: %s", g_fixture_err)

START_TEST(test_paths)
{
    NEED_FIXTURE();
    if (studio_missing("test_paths"))
        return;
    server s;
    int rc;
    static const char *const args[] = {"--port", "0", NULL};
    ck_assert(start(&s, "paths", &rc, args));
    static char body[1 << 20];
    ck_assert_int_eq(get(&s, "/files/setup.ini", body, sizeof body), 200);
    ck_assert_msg(strstr(body, "model = face.fmf"), "%s", body);
    ck_assert_int_eq(get(&s, "/files/shot00_neutral_room.pgm", body, sizeof body), 200);
    ck_assert_int_eq(get(&s, "/files/./manifest.tsv", body, sizeof body), 200);
    ck_assert_int_eq(get(&s, "/", body, sizeof body), 200);
    ck_assert_msg(strstr(body, "fmsetup studio") && !strstr(body, "http://") &&
                      !strstr(body, "https://"),
                  "the page names an outside address (a CDN?)");
    static const char *const refused[] = {
        "/files/../secret.txt", "/files/..", "/files/sub/../../secret.txt",
        "/files/%2e%2e/secret.txt", "/files/..%2fsecret.txt", "/files/%2E%2E%2Fsecret.txt",
        "/files/%252e%252e/secret.txt", "/files//tmp/secret.txt", "/files/link.txt",
        "/files/", "/files/sub", "/files/..\\secret.txt", "/../secret.txt", "/files/../../../../etc/passwd",
    };
    for (size_t i = 0; i < sizeof refused / sizeof refused[0]; i++) {
        char p[700];
        snprintf(p, sizeof p, "%s", refused[i]);
        if (!strcmp(refused[i], "/files//tmp/secret.txt"))
            snprintf(p, sizeof p, "/files/%s", g_secret); /* absolute: /files//abs/path */
        int st = get(&s, p, body, sizeof body);
        ck_assert_msg(st == 404 && !strstr(body, SECRET), "GET %s: %d '%.100s'", p, st, body);
    }
    stop(&s);
}
END_TEST

START_TEST(test_token)
{
    NEED_FIXTURE();
    if (studio_missing("test_token"))
        return;
    server s;
    int rc;
    static const char *const args[] = {"--port", "0", "--source", g_cam, NULL};
    ck_assert(start(&s, "token", &rc, args));
    ck_assert_int_eq((int)strlen(s.token), 32);
    static char body[1 << 20];
    char pts[600], img[600], bad_tok[64];
    snprintf(pts, sizeof pts, "%s/shot00_neutral_room.pts", g_dir);
    snprintf(img, sizeof img, "%s/shot03_neutral_t1.png", g_dir);
    size_t n0;
    uint8_t *before = tt_read_file(pts, &n0);

    /* GET needs no token and changes nothing */
    ck_assert_int_eq(get(&s, "/api/state", body, sizeof body), 200);
    ck_assert_msg(strstr(body, "\"protocol\":[") != NULL, "%.200s", body);
    ck_assert_int_eq(get(&s, "/api/capture?shot=3&lighting=t1", body, sizeof body), 404);

    /* the moved landmarks as the page sends them */
    char data[8192] = "";
    for (int k = 0; k < g_nl; k++) {
        char v[40];
        snprintf(v, sizeof v, "%d %d ", 10 + k % 40, 20 + k % 20);
        strcat(data, v);
    }
    snprintf(bad_tok, sizeof bad_tok, "%s", s.token);
    bad_tok[0] = bad_tok[0] == 'a' ? 'b' : 'a';
    const char *wrong[] = {NULL, "", bad_tok, "0123", s.token + 1};
    for (size_t i = 0; i < sizeof wrong / sizeof wrong[0]; i++) {
        ck_assert_int_eq(post(&s, "/api/pts?image=shot00_neutral_room.pgm", wrong[i], data, body,
                              sizeof body), 403);
        ck_assert_int_eq(post(&s, "/api/capture?shot=3&lighting=t1", wrong[i], NULL, body, sizeof body),
                         403);
        ck_assert_int_eq(post(&s, "/api/train", wrong[i], NULL, body, sizeof body), 403);
        ck_assert_int_eq(post(&s, "/api/label", wrong[i], NULL, body, sizeof body), 403);
    }
    ck_assert_int_eq(http("127.0.0.1", s.port, "PUT", "/files/setup.ini", NULL, "x", 1, body,
                          sizeof body), 405);
    ck_assert_int_eq(http("127.0.0.1", s.port, "DELETE", "/files/setup.ini", NULL, NULL, 0, body,
                          sizeof body), 405);
    size_t n1;
    uint8_t *still = tt_read_file(pts, &n1);
    ck_assert_msg(n0 == n1 && memcmp(before, still, n0) == 0, "a refused POST changed %s", pts);
    free(still);
    ck_assert_msg(access(img, F_OK) != 0, "a refused capture wrote %s", img);

    /* with the token: bad arguments are refused, good ones do it */
    ck_assert_int_eq(post(&s, "/api/capture?shot=99&lighting=t1", s.token, NULL, body, sizeof body), 400);
    ck_assert_int_eq(post(&s, "/api/capture?shot=3x&lighting=t1", s.token, NULL, body, sizeof body), 400);
    ck_assert_int_eq(post(&s, "/api/capture?shot=3&lighting=../x", s.token, NULL, body, sizeof body), 400);
    ck_assert_int_eq(post(&s, "/api/pts?image=../secret.txt", s.token, data, body, sizeof body), 404);
    ck_assert_int_eq(post(&s, "/api/pts?image=shot00_neutral_room.pgm", s.token, "1 2 3", body,
                          sizeof body), 400);
    ck_assert_int_eq(post(&s, "/api/pts?image=shot00_neutral_room.pgm", s.token, "nan 2", body,
                          sizeof body), 400);
    static char big[300 << 10];
    memset(big, '1', sizeof big - 1);
    ck_assert_int_eq(http("127.0.0.1", s.port, "POST", "/api/pts?image=shot00_neutral_room.pgm",
                          "", big, sizeof big - 1, body, sizeof body), 403);
    char h[200];
    snprintf(h, sizeof h, "X-Studio-Token: %s\r\n", s.token);
    ck_assert_int_eq(http("127.0.0.1", s.port, "POST", "/api/pts?image=shot00_neutral_room.pgm", h,
                          big, sizeof big - 1, body, sizeof body), 413);
    ck_assert_int_eq(post(&s, "/api/pts?image=shot00_neutral_room.pgm", s.token, data, body,
                          sizeof body), 200);
    float *xy;
    int n;
    char err[512];
    ck_assert_int_eq(fmio_pts_read(pts, g_nl, &xy, &n, err, sizeof err), FM_OK);
    ck_assert_float_eq(xy[2 * 5], 15.0f);
    ck_assert_float_eq(xy[2 * 5 + 1], 25.0f);
    free(xy);
    /* the camera's frame (the single image, played in a loop) as shot 3 */
    int st = 0;
    for (int t = 0; t < 50 && (st = post(&s, "/api/capture?shot=3&lighting=t1", s.token, NULL, body,
                                         sizeof body)) == 503; t++)
        usleep(100000); /* the first frame */
    ck_assert_msg(st == 200 && strstr(body, "shot03_neutral_t1.png"), "%d %s", st, body);
    ck_assert_msg(access(img, F_OK) == 0, "no %s", img);
    char man[600];
    snprintf(man, sizeof man, "%s/manifest.tsv", g_dir);
    char *m = tt_slurp(man);
    ck_assert_msg(m && strstr(m, "shot03_neutral_t1.png\tneutral\tt1") &&
                      strstr(m, "shot00_neutral_room.pgm"),
                  "%s", m ? m : "");
    free(m);
    free(before);
    stop(&s);
    /* the token is per session */
    server s2;
    ck_assert(start(&s2, "token2", &rc, args));
    ck_assert_str_ne(s2.token, s.token);
    ck_assert_int_eq(post(&s2, "/api/label", s.token, NULL, body, sizeof body), 403);
    stop(&s2);
}
END_TEST

START_TEST(test_loopback)
{
    NEED_FIXTURE();
    if (studio_missing("test_loopback"))
        return;
    static char body[1 << 16];
    server s;
    int rc;
    static const char *const def[] = {"--port", "0", NULL};
    ck_assert(start(&s, "lo", &rc, def));
    ck_assert_int_eq(http("127.0.0.1", s.port, "GET", "/api/state", NULL, NULL, 0, body, sizeof body), 200);
    ck_assert_int_eq(http("127.0.0.2", s.port, "GET", "/api/state", NULL, NULL, 0, body, sizeof body), -1);
    stop(&s);
    char *e = tt_slurp(s.err);
    ck_assert_msg(e && !strstr(e, "warning"), "%s", e ? e : "");
    free(e);

    static const char *const lo2[] = {"--port", "0", "--listen", "127.0.0.2", NULL};
    ck_assert(start(&s, "lo2", &rc, lo2));
    ck_assert_int_eq(http("127.0.0.2", s.port, "GET", "/api/state", NULL, NULL, 0, body, sizeof body), 200);
    ck_assert_int_eq(http("127.0.0.1", s.port, "GET", "/api/state", NULL, NULL, 0, body, sizeof body), -1);
    stop(&s);
    e = tt_slurp(s.err);
    ck_assert_msg(e && !strstr(e, "warning"), "%s", e ? e : "");
    free(e);

    /* a loopback studio answers loopback names only (no DNS rebinding) */
    ck_assert(start(&s, "host", &rc, def));
    static const char *const hosts_ok[] = {"localhost", "LOCALHOST:1", "127.0.0.1", "127.1.2.3:80",
                                           "[::1]", "[::1]:8765"};
    static const char *const hosts_bad[] = {"evil.example", "evil.example:8765", "127.0.0.1.evil.example",
                                            "localhost.evil.example", "[::2]", "10.0.0.1", ""};
    for (int pass = 0; pass < 2; pass++) {
        const char *const *list = pass ? hosts_bad : hosts_ok;
        int n = pass ? (int)(sizeof hosts_bad / sizeof hosts_bad[0]) : (int)(sizeof hosts_ok / sizeof hosts_ok[0]);
        for (int i = 0; i < n; i++) {
            char h[200];
            snprintf(h, sizeof h, "Host: %s\r\n", list[i]);
            int st = http("127.0.0.1", s.port, "GET", "/files/setup.ini", h, NULL, 0, body, sizeof body);
            ck_assert_msg(pass ? st == 421 && !strstr(body, "model =") : st == 200, "Host %s: %d",
                          list[i], st);
        }
    }
    stop(&s);

    static const char *const any[] = {"--port", "0", "--listen", "0.0.0.0", NULL};
    ck_assert(start(&s, "any", &rc, any));
    ck_assert_int_eq(http("127.0.0.1", s.port, "GET", "/api/state", NULL, NULL, 0, body, sizeof body), 200);
    ck_assert_int_eq(http("127.0.0.2", s.port, "GET", "/api/state", NULL, NULL, 0, body, sizeof body), 200);
    stop(&s);
    e = tt_slurp(s.err);
    ck_assert_msg(e && strstr(e, "warning: listening on 0.0.0.0, not loopback"), "%s", e ? e : "");
    free(e);

    static const char *const bad[] = {"--port", "0", "--listen", "localhost", NULL};
    ck_assert(!start(&s, "badaddr", &rc, bad));
    ck_assert_int_eq(rc, 2);
    static const char *const badport[] = {"--port", "70000", NULL};
    ck_assert(!start(&s, "badport", &rc, badport));
    ck_assert_int_eq(rc, 2);
}
END_TEST

/* The fixture, without Check's assertions (main runs it before the runner). */
static int make_fixture(void)
{
    char cmd[2048], path[700], err[512];
    snprintf(g_dir, sizeof g_dir, "%s/setup", g_tmp);
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s/sub'", g_tmp, g_dir);
    if (system(cmd) != 0)
        return snprintf(g_fixture_err, sizeof g_fixture_err, "%s failed", cmd), 0;
    fmf_face face;
    fmf_face_init(&face);
    snprintf(path, sizeof path, "%s/face.fmf", g_dir);
    fm_status st = fmf_face_synth(&face, 1, err, sizeof err);
    if (st == FM_OK)
        st = fmf_face_write(&face, path, err, sizeof err);
    g_nl = (int)face.n_landmarks;
    fmf_face_free(&face);
    if (st != FM_OK)
        return snprintf(g_fixture_err, sizeof g_fixture_err, "face: %s", err), 0;
    fmio_image im;
    if (fmio_image_alloc(&im, 64, 48, 1, err, sizeof err) != FM_OK)
        return snprintf(g_fixture_err, sizeof g_fixture_err, "%s", err), 0;
    for (int i = 0; i < 64 * 48; i++)
        im.data[i] = (uint8_t)(i * 7);
    snprintf(path, sizeof path, "%s/shot00_neutral_room.pgm", g_dir);
    st = fmio_image_save(path, &im, err, sizeof err);
    snprintf(g_cam, sizeof g_cam, "%s/camera.pgm", g_tmp);
    if (st == FM_OK)
        st = fmio_image_save(g_cam, &im, err, sizeof err);
    fmio_image_free(&im);
    if (st != FM_OK)
        return snprintf(g_fixture_err, sizeof g_fixture_err, "%s", err), 0;
    float xy[2 * FM_MAX_LANDMARKS];
    for (int k = 0; k < 2 * g_nl; k++)
        xy[k] = (float)(k % 40);
    snprintf(path, sizeof path, "%s/shot00_neutral_room.pts", g_dir);
    if (fmio_pts_write(path, xy, g_nl, err, sizeof err) != FM_OK)
        return snprintf(g_fixture_err, sizeof g_fixture_err, "%s", err), 0;
    snprintf(cmd, sizeof cmd,
             "cd '%s' && printf 'model = face.fmf\\n' > setup.ini && "
             "printf 'image\\texpression\\tlighting\\nshot00_neutral_room.pgm\\tneutral\\troom\\n' "
             "> manifest.tsv && echo '" SECRET "' > ../secret.txt && ln -s ../secret.txt link.txt",
             g_dir);
    if (system(cmd) != 0)
        return snprintf(g_fixture_err, sizeof g_fixture_err, "%s failed", cmd), 0;
    snprintf(g_secret, sizeof g_secret, "%s/secret.txt", g_tmp);
    return 1;
}

int main(void)
{
    snprintf(g_bin, sizeof g_bin, "%s/bin", check_env_or("FM_BUILD", "build"));
    snprintf(g_tmp, sizeof g_tmp, "%s/fmsetup_studio", check_env_or("FM_TMP", "/tmp"));
    if (g_tmp[0] != '/') { /* the absolute-path case needs an absolute secret */
        char cwd[200];
        if (getcwd(cwd, sizeof cwd)) {
            char t[256];
            snprintf(t, sizeof t, "%.100s/%.150s", cwd, g_tmp);
            snprintf(g_tmp, sizeof g_tmp, "%s", t);
        }
    }
    g_ready = make_fixture();
    Suite *s = suite_create("fmsetup_studio");
    TCase *tc = tcase_create("studio");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_paths);
    tcase_add_test(tc, test_token);
    tcase_add_test(tc, test_loopback);
    suite_add_tcase(s, tc);
    return check_run_suite(s);
}
