/*
 * fmeval plot - SVG line plots of per-frame landmark error, written by hand
 * (no plotting library): error per frame, or the cumulative error curve
 * (share of frames whose RMSE is at most x).
 *
 *   fmeval plot OUT.svg [--kind frames|cdf] [--title T] [--xlabel T] [--xmax X] [--ymax Y]
 *               NAME=PERFRAME.csv ...
 *
 * PERFRAME.csv is written by `fmeval compare --per-frame`: the columns frame
 * and rmse_px (others ignored).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmeval.h"
#include "io/motion_csv.h"
#include "io/number.h"
#include "io/outfile.h"

#define MAX_SERIES 12
#define PLOT_W 720
#define PLOT_H 400
#define MARGIN_L 64
#define MARGIN_R 180
#define MARGIN_T 36
#define MARGIN_B 48

static const char *const COLOURS[MAX_SERIES] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e",
                                                "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                                                "#bcbd22", "#17becf", "#000000", "#aec7e8"};

typedef struct series {
    const char *name;
    long n;
    double *x, *y; /* frame, rmse */
} series;

static void usage(FILE *f)
{
    fprintf(f, "usage: fmeval plot OUT.svg [options] NAME=PERFRAME.csv ...\n"
               "\n"
               "Draws the per-frame landmark error files of `fmeval compare --per-frame` as\n"
               "an SVG line plot, one line per NAME (at most 12).\n"
               "\n"
               "options:\n"
               "  --kind K     frames: RMSE (px) per frame (default); cdf: cumulative error\n"
               "               curve, the share of frames with RMSE <= x px\n"
               "  --title T    the title line\n"
               "  --xlabel T   the x-axis label (default: frame, or the RMSE threshold)\n"
               "  --xmax X     x-axis end (cdf default: 10 px, clipped at the worst error)\n"
               "  --ymax Y     y-axis end for --kind frames (default: the largest error,\n"
               "               at most 20 px; larger errors are drawn at the top edge)\n");
}

/* A "nice" tick step for the range [0, span] with about n ticks. */
static double nice_step(double span, int n)
{
    double raw = span / n, p = pow(10.0, floor(log10(raw))), m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

static void xml_text(FILE *f, const char *s)
{
    for (; *s; s++) {
        if (*s == '<')
            fputs("&lt;", f);
        else if (*s == '>')
            fputs("&gt;", f);
        else if (*s == '&')
            fputs("&amp;", f);
        else if (*s == '"')
            fputs("&quot;", f);
        else
            fputc(*s, f);
    }
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static int load_series(const char *arg, series *s)
{
    const char *eq = strchr(arg, '=');
    if (!eq || eq == arg || !eq[1]) {
        fprintf(stderr, "fmeval plot: '%s' is not NAME=FILE\n", arg);
        return -1;
    }
    static char names[MAX_SERIES][128];
    static int used;
    size_t len = (size_t)(eq - arg);
    if (len >= sizeof names[0])
        len = sizeof names[0] - 1;
    char *name = names[used++ % MAX_SERIES];
    memcpy(name, arg, len);
    name[len] = 0;
    s->name = name;
    const char *path = eq + 1;
    char err[512];
    fmio_csv_table t;
    if (fmio_csv_read(path, &t, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmeval plot: %s\n", err);
        return -1;
    }
    int cf = fmio_csv_col(&t, "frame"), ce = fmio_csv_col(&t, "rmse_px");
    if (cf < 0 || ce < 0 || t.n_rows == 0) {
        fprintf(stderr, "fmeval plot: %s: needs the columns frame and rmse_px and at least one row\n",
                path);
        fmio_csv_table_free(&t);
        return -1;
    }
    s->x = malloc(sizeof *s->x * (size_t)t.n_rows);
    s->y = malloc(sizeof *s->y * (size_t)t.n_rows);
    if (!s->x || !s->y) {
        fmio_csv_table_free(&t);
        fprintf(stderr, "fmeval plot: out of memory\n");
        return -1;
    }
    s->n = 0;
    for (long r = 0; r < t.n_rows; r++) {
        double x = fmio_csv_get(&t, r, cf), y = fmio_csv_get(&t, r, ce);
        if (!isfinite(x) || !isfinite(y) || y < 0) {
            fprintf(stderr, "fmeval plot: %s: line %ld: frame or rmse_px is not a number >= 0\n", path,
                    r + 2);
            fmio_csv_table_free(&t);
            return -1;
        }
        s->x[s->n] = x;
        s->y[s->n] = y;
        s->n++;
    }
    fmio_csv_table_free(&t);
    return 0;
}

int fmeval_plot_main(int argc, char **argv)
{
    const char *out = NULL, *title = "", *kind = "frames", *xlabel = NULL;
    double xmax = NAN, ymax = NAN;
    series ser[MAX_SERIES];
    int ns = 0, rc = 1;
    memset(ser, 0, sizeof ser);
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(a, "--kind") && v) {
            kind = v;
            i++;
            if (strcmp(kind, "frames") && strcmp(kind, "cdf")) {
                fprintf(stderr, "fmeval plot: --kind is frames or cdf, not '%s'\n", kind);
                return 2;
            }
        } else if (!strcmp(a, "--title") && v) {
            title = v;
            i++;
        } else if (!strcmp(a, "--xlabel") && v) {
            xlabel = v;
            i++;
        } else if ((!strcmp(a, "--xmax") || !strcmp(a, "--ymax")) && v) {
            double d;
            if (!fmio_parse_double(v, &d) || !(d > 0)) {
                fprintf(stderr, "fmeval plot: %s wants a positive number, got '%s'\n", a, v);
                return 2;
            }
            if (a[2] == 'x')
                xmax = d;
            else
                ymax = d;
            i++;
        } else if (a[0] == '-' && a[1]) {
            fprintf(stderr, "fmeval plot: unknown or incomplete option '%s' (try fmeval plot --help)\n", a);
            return 2;
        } else if (!out) {
            out = a;
        } else if (ns == MAX_SERIES) {
            fprintf(stderr, "fmeval plot: at most %d series\n", MAX_SERIES);
            return 2;
        } else {
            if (load_series(a, &ser[ns]) != 0)
                goto done;
            ns++;
        }
    }
    if (!out || ns == 0) {
        usage(stderr);
        rc = 2;
        goto done;
    }
    int cdf = !strcmp(kind, "cdf");
    double worst = 0, x0 = INFINITY, x1 = -INFINITY;
    for (int s = 0; s < ns; s++)
        for (long i = 0; i < ser[s].n; i++) {
            if (ser[s].y[i] > worst)
                worst = ser[s].y[i];
            if (ser[s].x[i] < x0)
                x0 = ser[s].x[i];
            if (ser[s].x[i] > x1)
                x1 = ser[s].x[i];
        }
    double ax0, ax1, ay1;
    if (cdf) {
        ax0 = 0;
        ax1 = isfinite(xmax) ? xmax : (worst < 10 && worst > 0 ? ceil(worst) : 10);
        ay1 = 100;
    } else {
        ax0 = x0;
        ax1 = x1 > x0 ? x1 : x0 + 1;
        ay1 = isfinite(ymax) ? ymax : (worst > 20 ? 20 : worst > 0 ? worst * 1.05 : 1);
    }
    char oerr[512];
    fmio_out *o;
    if (fmio_out_open(out, 0, &o, oerr, sizeof oerr) != FM_OK) {
        fprintf(stderr, "fmeval plot: %s\n", oerr);
        goto done;
    }
    FILE *f = fmio_out_file(o);
    const int W = PLOT_W, H = PLOT_H, pw = W - MARGIN_L - MARGIN_R, ph = H - MARGIN_T - MARGIN_B;
#define PX(xv) (MARGIN_L + ((xv) - ax0) / (ax1 - ax0) * pw)
#define PY(yv) (MARGIN_T + ph - (yv) / ay1 * ph)
    fprintf(f, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
               "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" "
               "viewBox=\"0 0 %d %d\" font-family=\"sans-serif\" font-size=\"12\">\n"
               "<rect width=\"%d\" height=\"%d\" fill=\"white\"/>\n",
            W, H, W, H, W, H);
    fprintf(f, "<text x=\"%d\" y=\"22\" font-size=\"14\">", MARGIN_L);
    xml_text(f, title);
    fprintf(f, "</text>\n");
    /* grid and ticks */
    double sx = nice_step(ax1 - ax0, 8), sy = nice_step(ay1, 5);
    for (double t = ceil(ax0 / sx) * sx; t <= ax1 + 1e-9; t += sx)
        fprintf(f, "<line x1=\"%.1f\" y1=\"%d\" x2=\"%.1f\" y2=\"%d\" stroke=\"#ddd\"/>"
                   "<text x=\"%.1f\" y=\"%d\" text-anchor=\"middle\">%g</text>\n",
                PX(t), MARGIN_T, PX(t), MARGIN_T + ph, PX(t), MARGIN_T + ph + 16, t);
    for (double t = 0; t <= ay1 + 1e-9; t += sy)
        fprintf(f, "<line x1=\"%d\" y1=\"%.1f\" x2=\"%d\" y2=\"%.1f\" stroke=\"#ddd\"/>"
                   "<text x=\"%d\" y=\"%.1f\" text-anchor=\"end\">%g</text>\n",
                MARGIN_L, PY(t), MARGIN_L + pw, PY(t), MARGIN_L - 6, PY(t) + 4, t);
    fprintf(f, "<rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"none\" stroke=\"black\"/>\n",
            MARGIN_L, MARGIN_T, pw, ph);
    fprintf(f, "<text x=\"%d\" y=\"%d\" text-anchor=\"middle\">", MARGIN_L + pw / 2, H - 10);
    xml_text(f, xlabel ? xlabel : cdf ? "landmark RMSE threshold (px)" : "frame");
    fprintf(f, "</text>\n");
    fprintf(f, "<text transform=\"translate(16,%d) rotate(-90)\" text-anchor=\"middle\">%s</text>\n",
            MARGIN_T + ph / 2, cdf ? "frames with RMSE at most x (%)" : "landmark RMSE (px)");
    for (int s = 0; s < ns; s++) {
        const series *q = &ser[s];
        fprintf(f, "<polyline class=\"series\" fill=\"none\" stroke=\"%s\" stroke-width=\"1.5\" points=\"",
                COLOURS[s]);
        if (cdf) {
            double *e = malloc(sizeof *e * (size_t)q->n);
            if (!e) {
                fmio_out_discard(o);
                fprintf(stderr, "fmeval plot: out of memory\n");
                goto done;
            }
            memcpy(e, q->y, sizeof *e * (size_t)q->n);
            qsort(e, (size_t)q->n, sizeof *e, cmp_double);
            /* a step curve: (0,0), then up by 1/n at each error value */
            fprintf(f, "%.1f,%.1f", PX(0.0), PY(0.0));
            for (long i = 0; i < q->n; i++) {
                double xv = e[i] < ax1 ? e[i] : ax1;
                fprintf(f, " %.1f,%.1f %.1f,%.1f", PX(xv), PY(100.0 * (double)i / (double)q->n), PX(xv),
                        PY(e[i] <= ax1 ? 100.0 * (double)(i + 1) / (double)q->n : 100.0 * (double)i / (double)q->n));
            }
            long below = 0;
            while (below < q->n && e[below] <= ax1)
                below++;
            fprintf(f, " %.1f,%.1f", PX(ax1), PY(100.0 * (double)below / (double)q->n));
            free(e);
        } else {
            for (long i = 0; i < q->n; i++) {
                double yv = q->y[i] < ay1 ? q->y[i] : ay1;
                fprintf(f, "%s%.1f,%.1f", i ? " " : "", PX(q->x[i]), PY(yv));
            }
        }
        fprintf(f, "\"/>\n");
        int ly = MARGIN_T + 10 + 18 * s;
        fprintf(f, "<line x1=\"%d\" y1=\"%d\" x2=\"%d\" y2=\"%d\" stroke=\"%s\" stroke-width=\"3\"/>"
                   "<text x=\"%d\" y=\"%d\">",
                MARGIN_L + pw + 10, ly, MARGIN_L + pw + 30, ly, COLOURS[s], MARGIN_L + pw + 36, ly + 4);
        xml_text(f, q->name);
        fprintf(f, "</text>\n");
    }
#undef PX
#undef PY
    fprintf(f, "</svg>\n");
    if (fmio_out_commit(o, oerr, sizeof oerr) != FM_OK) {
        fprintf(stderr, "fmeval plot: %s\n", oerr);
        goto done;
    }
    rc = 0;
done:
    for (int s = 0; s < ns; s++) {
        free(ser[s].x);
        free(ser[s].y);
    }
    return rc;
}
