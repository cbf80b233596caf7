/*
 * fmface - make and inspect libfm face-model files (.fmf).
 *
 *   fmface import ict DIR OUT             ICT FaceKit OBJ layout
 *   fmface import obj DIR OUT             neutral OBJ + one OBJ per blendshape
 *   fmface import facewarehouse FILE OUT  FaceWarehouse shape.bs (+ --core)
 *   fmface info FILE                      what a model holds
 *   fmface synth OUT [--seed S]           the procedural head (procedural.c)
 *
 * The format is documented in docs/face-model-format.md.
 */
#include "face/face.h"
#include "face/face_import.h"
#include "face/face_io.h"
#include "face/procedural.h"
#include "io/number.h"
#include "io/outfile.h"
#include "io/version.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#define ERR_SIZE 1024

static const char usage_main[] =
    "usage: fmface COMMAND [ARGS]\n"
    "\n"
    "Make and inspect libfm face models (.fmf, see docs/face-model-format.md).\n"
    "\n"
    "commands:\n"
    "  import ict DIR OUT             import the ICT FaceKit OBJ layout\n"
    "  import obj DIR OUT             import a neutral OBJ plus one OBJ per blendshape\n"
    "  import facewarehouse FILE OUT  import a FaceWarehouse shape.bs (and core tensor)\n"
    "  info FILE                      print what a face model holds\n"
    "  synth OUT [--seed S]           write the procedural head\n"
    "\n"
    "Run 'fmface COMMAND --help' for the options of a command, 'fmface --version'\n"
    "for the libfm version.\n";

static const char usage_import[] =
    "usage: fmface import ict DIR OUT [options]\n"
    "       fmface import obj DIR OUT [options]\n"
    "       fmface import facewarehouse FILE OUT [options]\n"
    "\n"
    "ict: DIR holds generic_neutral_mesh.obj, identity000.obj.. (as many as exist),\n"
    "     expression_names.txt with one NAME.obj per expression, landmarks68.txt.\n"
    "     Shapes are absolute positions; deltas from the neutral are stored.\n"
    "obj: DIR holds the neutral (the one *neutral*.obj, or --neutral) and one\n"
    "     NAME.obj per blendshape (absolute positions), named by blendshape_names.txt\n"
    "     when present, else every other *.obj with the neutral's vertex count. The\n"
    "     PNG texture named by map_Kd in the neutral's .mtl is loaded when present.\n"
    "facewarehouse: FILE is a shape.bs (int32 n_shapes, n_verts, n_faces, then\n"
    "     (n_shapes+1) x n_verts x 3 float32, neutral first).\n"
    "\n"
    "options (every importer):\n"
    "  --landmarks MAP      landmark map: lines 'index vertex' or\n"
    "                       'index v0 v1 v2 w0 w1 w2' (# comments), and optionally\n"
    "                       'silhouette SPEC' (the map's jaw line); replaces the\n"
    "                       layout's own landmarks\n"
    "  --silhouette SPEC    landmarks on the face contour, e.g. 0-14 or 0-16,27, or\n"
    "                       none (default: the map's silhouette line; 0-16 for ICT's\n"
    "                       own 68 points; else none)\n"
    "  --no-silhouette      no contour landmarks (--silhouette none)\n"
    "  --scale S            multiply all positions (default 1; models are in cm)\n"
    "  -q, --quiet          no progress on stderr\n"
    "obj only:\n"
    "  --neutral FILE       the neutral OBJ's file name in DIR\n"
    "facewarehouse only:\n"
    "  --core FILE          bilinear core tensor: int32 d0 d1 d2, then float32 data\n"
    "  --core-order ORDER   the dimensions in file order, slowest first\n"
    "                       (default id,expr,vert)\n"
    "  --names FILE         expression names, one per line (default fw_expr_01..)\n";

static const char usage_info[] =
    "usage: fmface info FILE\n"
    "\n"
    "Print what the face model FILE holds: vertices, identity modes, core tensor,\n"
    "expressions by name, landmarks (vertex or barycentric, silhouette flags),\n"
    "triangles, UVs, vertex colours, texture and the file size.\n";

static const char usage_synth[] =
    "usage: fmface synth OUT [--seed S]\n"
    "\n"
    "Write the procedural head (fmf_face_synth) to OUT. The same seed (default 1)\n"
    "gives the same file, byte for byte.\n";

static int is_help(const char *s)
{
    return strcmp(s, "--help") == 0 || strcmp(s, "-h") == 0 || strcmp(s, "help") == 0;
}

static int usage_error(const char *msg, const char *arg, const char *usage)
{
    fprintf(stderr, "fmface: %s%s%s\n\n%s", msg, arg ? ": " : "", arg ? arg : "", usage);
    return 2;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Through a temporary renamed at the end (tools/io/outfile.h): a device or
 * a directory is refused, and an old file is kept when anything fails. */
static int write_model(const fmf_face *face, const char *out)
{
    char err[ERR_SIZE];
    fmio_out *o;
    fm_status st = fmio_out_open(out, 0, &o, err, sizeof err);
    if (st == FM_OK) {
        st = fmf_face_write_stream(face, fmio_out_file(o), out, err, sizeof err);
        if (st == FM_OK)
            st = fmio_out_commit(o, err, sizeof err);
        else
            fmio_out_discard(o);
    }
    if (st != FM_OK) {
        fprintf(stderr, "fmface: %s (%s)\n", err, fm_status_name(st));
        return 1;
    }
    return 0;
}

static int cmd_import(int argc, char **argv)
{
    if (argc < 2 || is_help(argv[1]))
        return argc < 2 ? usage_error("import needs a layout", NULL, usage_import)
                        : (fputs(usage_import, stdout), 0);
    const char *kind = argv[1], *in = NULL, *out = NULL;
    fmf_import_opts o;
    memset(&o, 0, sizeof o);
    o.log = stderr;
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        const char **dst = NULL;
        if (is_help(a)) {
            fputs(usage_import, stdout);
            return 0;
        } else if (!strcmp(a, "-q") || !strcmp(a, "--quiet")) {
            o.log = NULL;
            continue;
        } else if (!strcmp(a, "--landmarks")) {
            dst = &o.landmarks;
        } else if (!strcmp(a, "--silhouette")) {
            dst = &o.silhouette;
        } else if (!strcmp(a, "--no-silhouette")) {
            o.silhouette = "none"; /* the opt-out of the map's or the layout's jaw line */
            continue;
        } else if (!strcmp(a, "--neutral") && !strcmp(kind, "obj")) {
            dst = &o.neutral;
        } else if (!strcmp(a, "--core") && !strcmp(kind, "facewarehouse")) {
            dst = &o.core;
        } else if (!strcmp(a, "--core-order") && !strcmp(kind, "facewarehouse")) {
            dst = &o.core_order;
        } else if (!strcmp(a, "--names") && !strcmp(kind, "facewarehouse")) {
            dst = &o.names;
        } else if (!strcmp(a, "--scale")) {
            if (i + 1 >= argc)
                return usage_error("--scale needs a value", NULL, usage_import);
            if (!fmio_parse_float(argv[++i], &o.scale) || !(o.scale > 0.0f) || o.scale > 1e6f)
                return usage_error("--scale needs a positive number", argv[i], usage_import);
            continue;
        } else if (a[0] == '-' && a[1]) {
            return usage_error("unknown option", a, usage_import);
        } else if (!in) {
            in = a;
            continue;
        } else if (!out) {
            out = a;
            continue;
        } else {
            return usage_error("too many arguments", a, usage_import);
        }
        if (i + 1 >= argc)
            return usage_error("option needs a value", a, usage_import);
        *dst = argv[++i];
    }
    if (!in || !out)
        return usage_error("import needs an input and an output", NULL, usage_import);
    fmf_face face;
    char err[ERR_SIZE];
    fm_status st;
    /* A bad output is found before a long import. */
    if ((st = fmio_out_check(out, 0, err, sizeof err)) != FM_OK) {
        fprintf(stderr, "fmface: %s (%s)\n", err, fm_status_name(st));
        return 1;
    }
    double t0 = now_s();
    if (!strcmp(kind, "ict"))
        st = fmf_import_ict(in, &o, &face, err, sizeof err);
    else if (!strcmp(kind, "obj"))
        st = fmf_import_obj(in, &o, &face, err, sizeof err);
    else if (!strcmp(kind, "facewarehouse"))
        st = fmf_import_facewarehouse(in, &o, &face, err, sizeof err);
    else
        return usage_error("unknown layout (ict, obj or facewarehouse)", kind, usage_import);
    if (st != FM_OK) {
        fprintf(stderr, "fmface: %s (%s)\n", err, fm_status_name(st));
        return 1;
    }
    double t1 = now_s();
    int rc = write_model(&face, out);
    if (rc == 0 && o.log)
        fprintf(o.log, "wrote %s: %ld vertices, %ld identity modes, %ld expressions, %ld landmarks "
                       "(import %.2f s, write %.2f s)\n",
                out, (long)face.n_verts, (long)face.n_id, (long)face.n_expr, (long)face.n_landmarks, t1 - t0,
                now_s() - t1);
    fmf_face_free(&face);
    return rc;
}

/* "0-16,27" from the silhouette flags. */
static void print_ranges(const fmf_face *f)
{
    int first = 1;
    for (int32_t k = 0; k < f->n_landmarks; k++) {
        if (!f->landmarks[k].silhouette)
            continue;
        int32_t e = k;
        while (e + 1 < f->n_landmarks && f->landmarks[e + 1].silhouette)
            e++;
        printf(first ? "%ld" : ",%ld", (long)k);
        if (e > k)
            printf("-%ld", (long)e);
        first = 0;
        k = e;
    }
}

static int cmd_info(int argc, char **argv)
{
    if (argc >= 2 && is_help(argv[1])) {
        fputs(usage_info, stdout);
        return 0;
    }
    if (argc != 2)
        return usage_error("info needs exactly one FILE", NULL, usage_info);
    const char *path = argv[1];
    fmf_face f;
    char err[ERR_SIZE];
    fm_status st = fmf_face_read(&f, path, err, sizeof err);
    if (st != FM_OK) {
        fprintf(stderr, "fmface: %s (%s)\n", err, fm_status_name(st));
        return 1;
    }
    struct stat sb;
    long long size = stat(path, &sb) == 0 ? (long long)sb.st_size : -1;
    float lo[3] = {1e30f, 1e30f, 1e30f}, hi[3] = {-1e30f, -1e30f, -1e30f};
    for (size_t i = 0; i < (size_t)f.n_verts; i++)
        for (int c = 0; c < 3; c++) {
            float x = f.neutral[3 * i + (size_t)c];
            lo[c] = x < lo[c] ? x : lo[c];
            hi[c] = x > hi[c] ? x : hi[c];
        }
    printf("file          %s (%lld bytes)\n", path, size);
    printf("vertices      %ld\n", (long)f.n_verts);
    printf("bounds        x %.3f..%.3f  y %.3f..%.3f  z %.3f..%.3f\n", (double)lo[0], (double)hi[0],
           (double)lo[1], (double)hi[1], (double)lo[2], (double)hi[2]);
    printf("identity      %ld modes\n", (long)f.n_id);
    if (f.core_n_id > 0)
        printf("core tensor   %ld identities x %ld expressions x %ld coordinates\n", (long)f.core_n_id,
               (long)f.core_n_expr, (long)f.n_verts * 3);
    else
        printf("core tensor   none\n");
    printf("expressions   %ld", (long)f.n_expr);
    for (int32_t j = 0; j < f.n_expr; j++)
        printf("%s%s", j % 8 ? " " : "\n  ", f.expr_names[j]);
    printf("\n");
    int32_t n_bary = 0, n_sil = 0;
    for (int32_t k = 0; k < f.n_landmarks; k++) {
        const fmf_landmark *lm = &f.landmarks[k];
        n_bary += !(lm->v[0] == lm->v[1] && lm->v[1] == lm->v[2]) || lm->w[0] != 1.0f;
        n_sil += lm->silhouette;
    }
    printf("landmarks     %ld (%ld vertex, %ld barycentric; %ld silhouette", (long)f.n_landmarks,
           (long)(f.n_landmarks - n_bary), (long)n_bary, (long)n_sil);
    if (n_sil > 0) {
        printf(": ");
        print_ranges(&f);
    }
    printf(")\n");
    printf("triangles     %ld\n", (long)f.n_tris);
    printf("uvs           %s\n", f.tri_uv ? "per triangle corner" : "none");
    printf("vertex rgb    %s\n", f.vert_rgb ? "yes" : "none");
    if (f.texture)
        printf("texture       %ldx%ld %s\n", (long)f.tex_w, (long)f.tex_h, f.tex_channels == 3 ? "RGB" : "gray");
    else
        printf("texture       none\n");
    fmf_face_free(&f);
    return 0;
}

static int cmd_synth(int argc, char **argv)
{
    const char *out = NULL;
    unsigned long seed = 1;
    for (int i = 1; i < argc; i++) {
        if (is_help(argv[i])) {
            fputs(usage_synth, stdout);
            return 0;
        } else if (!strcmp(argv[i], "--seed")) {
            char *end;
            if (i + 1 >= argc)
                return usage_error("--seed needs a value", NULL, usage_synth);
            seed = strtoul(argv[++i], &end, 0);
            if (*end || !argv[i][0] || seed > 0xFFFFFFFFul)
                return usage_error("--seed needs an unsigned 32-bit integer", argv[i], usage_synth);
        } else if (argv[i][0] == '-' && argv[i][1]) {
            return usage_error("unknown option", argv[i], usage_synth);
        } else if (!out) {
            out = argv[i];
        } else {
            return usage_error("too many arguments", argv[i], usage_synth);
        }
    }
    if (!out)
        return usage_error("synth needs an output file", NULL, usage_synth);
    fmf_face f;
    char err[ERR_SIZE];
    fmf_face_init(&f);
    fm_status st = fmf_face_synth(&f, (uint32_t)seed, err, sizeof err);
    if (st != FM_OK) {
        fprintf(stderr, "fmface: synth: %s (%s)\n", err, fm_status_name(st));
        return 1;
    }
    int rc = write_model(&f, out);
    fmf_face_free(&f);
    return rc;
}

int main(int argc, char **argv)
{
    if (argc < 2)
        return usage_error("no command", NULL, usage_main);
    if (fmio_version_option(argc, argv, "fmface"))
        return 0;
    const char *cmd = argv[1];
    if (is_help(cmd)) {
        fputs(usage_main, stdout);
        return 0;
    }
    fmio_out_remove_on_signal(); /* ^C leaves no temporaries (outfile.h) */
    if (!strcmp(cmd, "import"))
        return cmd_import(argc - 1, argv + 1);
    if (!strcmp(cmd, "info"))
        return cmd_info(argc - 1, argv + 1);
    if (!strcmp(cmd, "synth"))
        return cmd_synth(argc - 1, argv + 1);
    return usage_error("unknown command", cmd, usage_main);
}
