/* Check suite: the stack bound of fm.h (FM_STACK_BYTES) holds for every
 * public entry point of libfm. The runtime's objects are compiled with
 * GCC's -fcallgraph-info=su (the Makefile, when the compiler has it and the
 * build optimizes), which writes beside each object a .ci call graph: every
 * function with its frame in bytes, and its calls. This test reads them all
 * ($FM_BUILD/obj/src/runtime), sums the frames of the worst call chain from
 * each fm_* function (an indirect call, through the kernel table, counts as
 * the worst of every kernel variant fm__*_{c,sse2,ssse3,sse41,avx2,neon};
 * recursion fails the test), and checks each sum and each single frame
 * against the bound. Calls into libc / libm (memcpy, memset, atan2f, ...)
 * count 0 here: their share is the allowance FM_STACK_LIBC_BYTES that the
 * bound of fm.h adds (docs/runtime.md, "Stack").
 *
 * FM_STACK_CI=1 (set by make check when the graphs are built) makes the
 * test required; otherwise it says why it skips. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fm.h"

#define MAX_NODES 2048
#define MAX_EDGES 8192

typedef struct {
    char title[160], name[96];
    long bytes;   /* -1: no frame known (an external or the indirect placeholder) */
    int bounded;  /* 0: GCC said "dynamic" without "bounded" */
    int state;    /* DFS: 0 new, 1 on the path, 2 done */
    long worst;   /* the frame plus the worst callee chain */
    int next;     /* the callee on the worst chain, -1 none */
} node;

static node g_n[MAX_NODES];
static int g_nn;
static int g_src[MAX_EDGES], g_dst[MAX_EDGES], g_ne;

static int node_of(const char *title)
{
    for (int i = 0; i < g_nn; i++)
        if (!strcmp(g_n[i].title, title))
            return i;
    ck_assert_int_lt(g_nn, MAX_NODES);
    node *n = &g_n[g_nn];
    memset(n, 0, sizeof *n);
    snprintf(n->title, sizeof n->title, "%s", title);
    n->bytes = -1;
    n->next = -1;
    return g_nn++;
}

/* The text between the quotes after key in line, into out. */
static int quoted(const char *line, const char *key, char *out, size_t cap)
{
    const char *p = strstr(line, key);
    if (!p)
        return 0;
    p = strchr(p + strlen(key), '"');
    if (!p)
        return 0;
    const char *e = strchr(p + 1, '"');
    if (!e || (size_t)(e - p - 1) >= cap)
        return 0;
    memcpy(out, p + 1, (size_t)(e - p - 1));
    out[e - p - 1] = 0;
    return 1;
}

static void read_graph(const char *path)
{
    FILE *f = fopen(path, "r");
    ck_assert_msg(f != NULL, "cannot read %s", path);
    char line[2048];
    while (fgets(line, sizeof line, f)) {
        char a[160], b[512];
        if (!strncmp(line, "node:", 5) && quoted(line, "title:", a, sizeof a) &&
            quoted(line, "label:", b, sizeof b)) {
            node *n = &g_n[node_of(a)];
            /* label: NAME\nFILE:LINE:COL\nN bytes (KIND) for a function defined here */
            const char *nl = strstr(b, "\\n");
            size_t len = nl ? (size_t)(nl - b) : strlen(b);
            if (len < sizeof n->name) {
                memcpy(n->name, b, len);
                n->name[len] = 0;
            }
            const char *by = strstr(b, " bytes (");
            if (by) {
                const char *q = by;
                while (q > b && q[-1] >= '0' && q[-1] <= '9')
                    q--;
                n->bytes = strtol(q, NULL, 10);
                n->bounded = !strstr(by, "dynamic") || strstr(by, "bounded") != NULL;
            }
        } else if (!strncmp(line, "edge:", 5) && quoted(line, "sourcename:", a, sizeof a) &&
                   quoted(line, "targetname:", b, sizeof b)) {
            ck_assert_int_lt(g_ne, MAX_EDGES);
            g_src[g_ne] = node_of(a);
            g_dst[g_ne] = node_of(b);
            g_ne++;
        }
    }
    fclose(f);
}

/* A kernel variant, a possible target of the indirect calls. */
static int is_kernel(const node *n)
{
    static const char *suffix[] = {"_c", "_sse2", "_ssse3", "_sse41", "_avx2", "_neon"};
    if (n->bytes < 0 || strncmp(n->name, "fm__", 4) != 0)
        return 0;
    size_t l = strlen(n->name);
    for (size_t i = 0; i < sizeof suffix / sizeof suffix[0]; i++) {
        size_t s = strlen(suffix[i]);
        if (l > s && !strcmp(n->name + l - s, suffix[i]))
            return 1;
    }
    return 0;
}

static long worst(int i)
{
    node *n = &g_n[i];
    if (n->state == 2)
        return n->worst;
    ck_assert_msg(n->state == 0, "recursion through %s: no static stack bound", n->title);
    n->state = 1;
    long best = 0;
    const int indirect = !strcmp(n->title, "__indirect_call");
    for (int j = 0; j < (indirect ? g_nn : g_ne); j++) {
        const int c = indirect ? j : (g_src[j] == i ? g_dst[j] : -1);
        if (c < 0 || (indirect && !is_kernel(&g_n[c])))
            continue;
        const long w = worst(c);
        if (w > best) {
            best = w;
            n->next = c;
        }
    }
    n->worst = (n->bytes > 0 ? n->bytes : 0) + best;
    n->state = 2;
    return n->worst;
}

START_TEST(test_stack_bound)
{
    const char *need = getenv("FM_STACK_CI");
    if (!need || strcmp(need, "1") != 0) {
        fprintf(stderr, "test_stack: skipped: FM_STACK_CI is not 1 (make check sets it for a GCC "
                        "build with -O2/-O3/-Os and without SANITIZE)\n");
        return;
    }
    const char *b = getenv("FM_BUILD") ? getenv("FM_BUILD") : "build";
    char cmd[600];
    snprintf(cmd, sizeof cmd, "find '%s/obj/src/runtime' -name '*.ci' | sort", b);
    FILE *p = popen(cmd, "r");
    ck_assert_ptr_nonnull(p);
    char path[1024];
    int files = 0;
    while (fgets(path, sizeof path, p)) {
        path[strcspn(path, "\n")] = 0;
        read_graph(path);
        files++;
    }
    pclose(p);
    ck_assert_msg(files >= 5, "only %d call graphs under %s/obj/src/runtime", files, b);
    int entries = 0;
    long top = 0;
    for (int i = 0; i < g_nn; i++) {
        const node *n = &g_n[i];
        if (n->bytes < 0)
            continue;
        ck_assert_msg(n->bounded, "%s has an unbounded (dynamic) frame", n->title);
        ck_assert_msg(n->bytes <= FM_STACK_BYTES - FM_STACK_LIBC_BYTES, "%s: a frame of %ld bytes",
                      n->title, n->bytes);
        /* the public API: fm_ and a letter (fm__ is internal) */
        if (strncmp(n->name, "fm_", 3) != 0 || n->name[3] == '_' || strchr(n->title, ':'))
            continue;
        const long w = worst(i);
        entries++;
        char chain[1024] = "";
        size_t len = 0;
        for (int c = i; c >= 0 && len + 100 < sizeof chain; c = g_n[c].next)
            len += (size_t)snprintf(chain + len, sizeof chain - len, "%s%s (%ld)", c == i ? "" : " > ",
                                    g_n[c].name[0] ? g_n[c].name : g_n[c].title,
                                    g_n[c].bytes > 0 ? g_n[c].bytes : 0);
        fprintf(stderr, "stack %6ld  %s\n", w, chain);
        ck_assert_msg(w + FM_STACK_LIBC_BYTES <= FM_STACK_BYTES,
                      "%s: %ld bytes of libfm frames + %d for libc/libm > FM_STACK_BYTES %d: %s",
                      n->name, w, FM_STACK_LIBC_BYTES, FM_STACK_BYTES, chain);
        top = w > top ? w : top;
    }
    fprintf(stderr, "stack: the worst of %d entry points %ld bytes (+ %d libc/libm) <= %d\n", entries,
            top, FM_STACK_LIBC_BYTES, FM_STACK_BYTES);
    ck_assert_msg(entries >= 20, "only %d public functions in the call graphs", entries);
}
END_TEST

static Suite *stack_suite(void)
{
    Suite *s = suite_create("stack");
    TCase *tc = tcase_create("stack");
    tcase_add_test(tc, test_stack_bound);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(stack_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
