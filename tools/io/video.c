/*
 * video.c - frame sources over files (Y4M, MJPEG, image folders, single
 * images, stdin) and the Y4M / MJPEG writers. Cameras are in v4l2.c.
 */
#include <dirent.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "io_internal.h"
#include "outfile.h"
#include "source_internal.h"

#include <linux/videodev2.h>
#include "video.h"

#define CHUNK ((size_t)1 << 16)
#define Y4M_LINE_MAX 4096

/* --- colour ----------------------------------------------------------------- */

static uint8_t clamp255(int v)
{
    return (uint8_t)(v < 0 ? 0 : v > 255 ? 255 : v);
}

/* JFIF full-range BT.601 in 16.16 fixed point. */
void fmio_rgb_to_ycc(uint8_t r, uint8_t g, uint8_t b, uint8_t *y, uint8_t *cb, uint8_t *cr)
{
    int R = r, G = g, B = b;
    *y = clamp255((19595 * R + 38470 * G + 7471 * B + 32768) >> 16);
    *cb = clamp255(((-11059 * R - 21709 * G + 32768 * B + 32768) >> 16) + 128);
    *cr = clamp255(((32768 * R - 27439 * G - 5329 * B + 32768) >> 16) + 128);
}

void fmio_ycc_to_rgb(uint8_t y, uint8_t cb, uint8_t cr, uint8_t *r, uint8_t *g, uint8_t *b)
{
    int Y = y, U = cb - 128, V = cr - 128;
    *r = clamp255(Y + ((91881 * V + 32768) >> 16));
    *g = clamp255(Y - ((22554 * U + 46802 * V - 32768) >> 16));
    *b = clamp255(Y + ((116130 * U + 32768) >> 16));
}

/* --- buffered reading --------------------------------------------------------- */

/* Make at least n unread bytes available (fewer only at end of file).
 * read(2), not fread: on a pipe or a live stream it returns what has
 * arrived, so a frame is handed out as soon as its last byte is in. */
static fm_status rd_fill(fmio_source *s, size_t n, char *err, size_t err_size)
{
    int fd = fileno(s->f);
    while (s->buf_len - s->buf_pos < n && !s->in_eof) {
        if (s->buf_pos > 0) { /* drop what was consumed */
            memmove(s->buf, s->buf + s->buf_pos, s->buf_len - s->buf_pos);
            s->buf_len -= s->buf_pos;
            s->buf_pos = 0;
        }
        size_t need = n - s->buf_len;
        if (s->buf_cap - s->buf_len < need || s->buf_cap - s->buf_len < CHUNK) {
            size_t cap = s->buf_len + (need > CHUNK ? need : CHUNK);
            if (cap < 2 * s->buf_cap)
                cap = 2 * s->buf_cap;
            if (cap > FMIO_MJPEG_MAX_FRAME + 2 * CHUNK)
                cap = FMIO_MJPEG_MAX_FRAME + 2 * CHUNK;
            if (cap < s->buf_len + need)
                return fmio__err(FM_E_PARSE, err, err_size, "%s: frame larger than %zu bytes",
                                 s->name, (size_t)FMIO_MJPEG_MAX_FRAME);
            uint8_t *nb = realloc(s->buf, cap);
            if (!nb)
                return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", s->name);
            s->buf = nb;
            s->buf_cap = cap;
        }
        ssize_t got = read(fd, s->buf + s->buf_len, s->buf_cap - s->buf_len);
        if (got < 0) {
            if (errno == EINTR)
                continue;
            return fmio__err(FM_E_IO, err, err_size, "%s: read error: %s", s->name,
                             strerror(errno));
        }
        if (got == 0)
            s->in_eof = 1;
        s->buf_len += (size_t)got;
    }
    return FM_OK;
}

/* Read exactly n bytes (buffer first, then straight from the file). Returns
 * the count read (< n at end of file or on a read error). */
static size_t rd_read(fmio_source *s, uint8_t *dst, size_t n)
{
    size_t have = s->buf_len - s->buf_pos;
    size_t k = have < n ? have : n;
    memcpy(dst, s->buf + s->buf_pos, k);
    s->buf_pos += k;
    int fd = fileno(s->f);
    while (k < n && !s->in_eof) {
        ssize_t got = read(fd, dst + k, n - k);
        if (got < 0 && errno == EINTR)
            continue;
        if (got <= 0) {
            s->in_eof = 1;
            break;
        }
        k += (size_t)got;
    }
    return k;
}

/* One '\n'-terminated line of at most max - 1 bytes into line. Returns 1, 0
 * at a clean end of file, -1 when too long or cut by the end of file. */
static int rd_line(fmio_source *s, char *line, size_t max, char *err, size_t err_size)
{
    size_t n = 0;
    for (;;) {
        if (s->buf_pos == s->buf_len && rd_fill(s, 1, err, err_size) != FM_OK)
            return -1;
        if (s->buf_pos == s->buf_len)
            return n == 0 ? 0 : -1;
        char c = (char)s->buf[s->buf_pos++];
        if (c == '\n') {
            line[n] = '\0';
            return 1;
        }
        if (n + 1 >= max)
            return -1;
        line[n++] = c;
    }
}

/* --- Y4M ------------------------------------------------------------------------ */

static fm_status y4m_open(fmio_source *s, char *err, size_t err_size)
{
    char line[Y4M_LINE_MAX];
    int r = rd_line(s, line, sizeof line, err, err_size);
    if (r != 1 || strncmp(line, "YUV4MPEG2", 9) != 0 || (line[9] != ' ' && line[9] != '\0'))
        return fmio__err(FM_E_PARSE, err, err_size, "%s: Y4M: bad or truncated header", s->name);
    long w = 0, h = 0, fn = 0, fd = 0;
    char cs[32] = "420jpeg";
    char *save = NULL;
    for (char *tok = strtok_r(line + 9, " ", &save); tok; tok = strtok_r(NULL, " ", &save)) {
        char *v = tok + 1;
        switch (tok[0]) {
        case 'W':
            if (!fmio_parse_long(v, 1, 1000000, &w))
                return fmio__err(FM_E_PARSE, err, err_size, "%s: Y4M: bad width '%s'", s->name,
                                 v);
            break;
        case 'H':
            if (!fmio_parse_long(v, 1, 1000000, &h))
                return fmio__err(FM_E_PARSE, err, err_size, "%s: Y4M: bad height '%s'", s->name,
                                 v);
            break;
        case 'F': {
            char *colon = strchr(v, ':');
            if (!colon)
                return fmio__err(FM_E_PARSE, err, err_size, "%s: Y4M: bad frame rate '%s'",
                                 s->name, v);
            *colon = '\0';
            if (!fmio_parse_long(v, 0, 1000000000L, &fn) ||
                !fmio_parse_long(colon + 1, 0, 1000000000L, &fd))
                return fmio__err(FM_E_PARSE, err, err_size, "%s: Y4M: bad frame rate", s->name);
            break;
        }
        case 'C':
            snprintf(cs, sizeof cs, "%s", v);
            break;
        case 'X':
            if (strcmp(tok, "XCOLORRANGE=LIMITED") == 0)
                s->limited = 1;
            break;
        case 'I': case 'A':
            break; /* interlacing and aspect: the frame is used as it is */
        default:
            return fmio__err(FM_E_PARSE, err, err_size, "%s: Y4M: unknown header field '%s'",
                             s->name, tok);
        }
    }
    if (w == 0 || h == 0)
        return fmio__err(FM_E_PARSE, err, err_size, "%s: Y4M: header lacks W or H", s->name);
    if (w > FMIO_MAX_DIM || h > FMIO_MAX_DIM || (size_t)w * (size_t)h > FMIO_MAX_PIXELS)
        return fmio__err(FM_E_PARSE, err, err_size, "%s: Y4M: frame size %ldx%ld is too large",
                         s->name, w, h);
    int cw, ch, nc = 2;
    if (!strcmp(cs, "420jpeg") || !strcmp(cs, "420") || !strcmp(cs, "420paldv") ||
        !strcmp(cs, "420mpeg2")) {
        cw = (int)((w + 1) / 2);
        ch = (int)((h + 1) / 2);
    } else if (!strcmp(cs, "422")) {
        cw = (int)((w + 1) / 2);
        ch = (int)h;
    } else if (!strcmp(cs, "444") || !strcmp(cs, "444alpha")) {
        cw = (int)w;
        ch = (int)h;
        s->alpha = !strcmp(cs, "444alpha");
    } else if (!strcmp(cs, "mono")) {
        cw = ch = nc = 0;
    } else {
        return fmio__err(FM_E_UNSUPPORTED, err, err_size,
                         "%s: Y4M: colour space C%s is not supported (8-bit 420, 422, 444, mono)",
                         s->name, cs);
    }
    s->width = (int)w;
    s->height = (int)h;
    s->chroma_w = cw;
    s->chroma_h = ch;
    s->n_chroma = nc;
    if (fn > 0 && fd > 0)
        s->fps = (double)fn / (double)fd;
    size_t extra = (size_t)nc * (size_t)cw * (size_t)ch + (s->alpha ? (size_t)w * (size_t)h : 0);
    if (s->want == 3) /* RGB output reads the Y plane into planes too */
        extra += (size_t)w * (size_t)h;
    s->planes = malloc(extra + 1);
    if (!s->planes)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", s->name);
    snprintf(s->desc, sizeof s->desc, "y4m %ldx%ld %.3g fps C%s", w, h, s->fps, cs);
    return FM_OK;
}

/* The Y4M frame in RGB into out (width x height x 3): y the Y plane, the
 * chroma in s->planes. */
static void y4m_rgb(const fmio_source *s, const uint8_t *y, uint8_t *out)
{
    size_t nc = (size_t)s->chroma_w * (size_t)s->chroma_h;
    const uint8_t *cb = s->planes, *cr = s->planes + nc;
    int sx = s->n_chroma ? (s->chroma_w == s->width ? 0 : 1) : 0;
    int sy = s->n_chroma ? (s->chroma_h == s->height ? 0 : 1) : 0;
    for (int j = 0; j < s->height; j++)
        for (int i = 0; i < s->width; i++) {
            uint8_t *o = out + 3 * ((size_t)j * s->width + i);
            int Y = y[(size_t)j * s->width + i];
            size_t ci = (size_t)(j >> sy) * s->chroma_w + (size_t)(i >> sx);
            int U = s->n_chroma ? cb[ci] : 128, V = s->n_chroma ? cr[ci] : 128;
            if (s->limited) { /* expand 16..235 / 16..240 to full range */
                Y = (Y - 16) * 255 / 219;
                U = (U - 128) * 255 / 224 + 128;
                V = (V - 128) * 255 / 224 + 128;
            }
            fmio_ycc_to_rgb(clamp255(Y), clamp255(U), clamp255(V), &o[0], &o[1], &o[2]);
        }
}

static fm_status y4m_next(fmio_source *s, char *err, size_t err_size)
{
    char line[Y4M_LINE_MAX];
    int r = rd_line(s, line, sizeof line, err, err_size);
    if (r == 0) {
        s->ended = 1;
        return FM_OK;
    }
    if (r < 0 || strncmp(line, "FRAME", 5) != 0 || (line[5] != ' ' && line[5] != '\0')) {
        s->ended = 1; /* lost sync: the stream ends here */
        return fmio__err(FM_E_PARSE, err, err_size, "%s: Y4M: frame %ld: bad FRAME line", s->name,
                         s->index);
    }
    if (!s->frame.data) {
        fm_status st = fmio_image_alloc(&s->frame, s->width, s->height, s->want, err, err_size);
        if (st)
            return st;
    }
    size_t ny = (size_t)s->width * (size_t)s->height;
    size_t nc = (size_t)s->chroma_w * (size_t)s->chroma_h;
    size_t extra = (size_t)s->n_chroma * nc + (s->alpha ? ny : 0);
    uint8_t *y = s->want == 1 ? s->frame.data : s->planes + extra;
    /* for RGB, the Y plane goes after the chroma in planes (sized below) */
    size_t got = rd_read(s, y, ny);
    got += rd_read(s, s->planes, extra);
    if (got != ny + extra) {
        s->ended = 1;
        return fmio__err(FM_E_PARSE, err, err_size,
                         "%s: Y4M: frame %ld is truncated (%zu of %zu bytes)", s->name, s->index,
                         got, ny + extra);
    }
    if (s->want == 3)
        y4m_rgb(s, y, s->frame.data);
    if (s->want_colour && s->want == 1) {
        if (!s->colour.data) {
            fm_status st = fmio_image_alloc(&s->colour, s->width, s->height, 3, err, err_size);
            if (st)
                return st;
        }
        y4m_rgb(s, y, s->colour.data);
    }
    return FM_OK;
}

/* --- MJPEG ------------------------------------------------------------------------ */

int fmio_mjpeg_find_frame(const uint8_t *buf, size_t len, size_t *start, size_t *end)
{
    size_t s = 0;
    while (s + 1 < len && !(buf[s] == 0xFF && buf[s + 1] == 0xD8))
        s++;
    if (s + 1 >= len) { /* no SOI: keep a trailing 0xFF, it may start one */
        *start = (len > 0 && buf[len - 1] == 0xFF) ? len - 1 : len;
        return 0;
    }
    *start = s;
    size_t p = s + 2;
    for (;;) {
        if (p + 2 > len)
            return 0;
        if (buf[p] != 0xFF) {
            *end = s + 2;
            return -1;
        }
        if (buf[p + 1] == 0xFF) { /* fill byte */
            p++;
            continue;
        }
        uint8_t m = buf[p + 1];
        if (m == 0xD9) {
            *end = p + 2;
            return 1;
        }
        if (m == 0xD8 || m == 0x00) { /* a new image before EOI: this one is cut */
            *end = m == 0xD8 ? p : p + 2;
            return -1;
        }
        if ((m >= 0xD0 && m <= 0xD7) || m == 0x01) {
            p += 2;
            continue;
        }
        if (p + 4 > len)
            return 0;
        size_t seg = ((size_t)buf[p + 2] << 8) | buf[p + 3];
        if (seg < 2) {
            *end = s + 2;
            return -1;
        }
        if (seg > len - p - 2)
            return 0;
        p += 2 + seg;
        if (m != 0xDA)
            continue;
        /* entropy-coded data: stuffed 0xFF00 and RSTn belong to it */
        for (;;) {
            if (p + 1 >= len)
                return 0;
            if (buf[p] != 0xFF) {
                p++;
                continue;
            }
            uint8_t n = buf[p + 1];
            if (n == 0x00 || (n >= 0xD0 && n <= 0xD7)) {
                p += 2;
                continue;
            }
            if (n == 0xFF) {
                p++;
                continue;
            }
            break; /* a marker: back to the segment loop */
        }
    }
}

fm_status fmio__jpeg_frame(fmio_source *s, const uint8_t *data, size_t used, const char *name,
                           char *err, size_t err_size)
{
    s->jpeg = data;
    s->jpeg_len = used;
    snprintf(s->jpeg_name, sizeof s->jpeg_name, "%s", name);
    s->valid[0] = s->valid[1] = 0;
    s->valid[2] = s->valid[3] = -1; /* whole, unless the crop says otherwise */
    /* the crop needs gray output; the colour copy is a whole frame anyway */
    fm_status st = s->crop_on && s->want == FMIO_GRAY && !s->want_colour
                       ? fmio_jpeg_decode_crop(data, used, s->crop, name, &s->frame, s->valid,
                                               err, err_size)
                       : fmio_jpeg_decode(data, used, s->want, name, &s->frame, err, err_size);
    /* the colour copy decodes again: the gray image stays libjpeg's own
     * gray output, exactly as without it */
    if (st == FM_OK && s->want_colour)
        st = fmio_jpeg_decode(data, used, 3, name, &s->colour, err, err_size);
    if (st)
        s->jpeg = NULL;
    return st;
}

void fmio_source_set_crop(fmio_source *s, const int box[4])
{
    if (!s)
        return;
    s->crop_on = box != NULL;
    if (box)
        memcpy(s->crop, box, sizeof s->crop);
}

fm_status fmio_source_refill(fmio_source *s, fmio_frame *frame, char *err, size_t err_size)
{
    if (!s || !frame || !s->jpeg || s->fatal)
        return fmio__err(FM_E_ARG, err, err_size, "%s: no frame to decode again",
                         s ? s->name : "source");
    const int on = s->crop_on;
    s->crop_on = 0;
    fm_status st = fmio__jpeg_frame(s, s->jpeg, s->jpeg_len, s->jpeg_name, err, err_size);
    s->crop_on = on;
    if (st)
        return st == FM_E_NOMEM ? FM_E_IO : FM_E_PARSE;
    frame->image = s->frame;
    fmio__frame_finish(s, frame);
    return FM_OK;
}

static fm_status mjpeg_next(fmio_source *s, char *err, size_t err_size)
{
    for (;;) {
        size_t start = 0, end = 0;
        int r = fmio_mjpeg_find_frame(s->buf + s->buf_pos, s->buf_len - s->buf_pos, &start, &end);
        if (r == 1) {
            const uint8_t *jp = s->buf + s->buf_pos + start;
            s->buf_pos += end;
            char nm[600];
            snprintf(nm, sizeof nm, "%s: frame %ld", s->name, s->index);
            return fmio__jpeg_frame(s, jp, end - start, nm, err, err_size);
        }
        if (r < 0) {
            s->buf_pos += end;
            return fmio__err(FM_E_PARSE, err, err_size,
                             "%s: frame %ld: corrupt JPEG structure (cut or bad marker)", s->name,
                             s->index);
        }
        /* need more data: drop the garbage before start, then read */
        s->buf_pos += start;
        if (s->in_eof) {
            int partial = s->buf_len - s->buf_pos >= 2;
            s->buf_pos = s->buf_len;
            s->ended = 1;
            if (partial)
                return fmio__err(FM_E_PARSE, err, err_size,
                                 "%s: frame %ld: truncated JPEG at the end of the file", s->name,
                                 s->index);
            return FM_OK;
        }
        /* below 1 MB ask for one more byte: read() returns what has come,
         * so a live stream is not held up; beyond that double the request,
         * so a runaway frame is rescanned O(log n) times */
        size_t have = s->buf_len - s->buf_pos;
        size_t req = have < ((size_t)1 << 20) ? have + 1 : 2 * have;
        if (req > FMIO_MJPEG_MAX_FRAME + CHUNK)
            req = FMIO_MJPEG_MAX_FRAME + CHUNK;
        fm_status st = have >= FMIO_MJPEG_MAX_FRAME
                           ? fmio__err(FM_E_PARSE, err, err_size,
                                       "%s: frame %ld: no JPEG end within %zu bytes", s->name,
                                       s->index, (size_t)FMIO_MJPEG_MAX_FRAME)
                           : rd_fill(s, req, err, err_size);
        if (st) { /* read error or a runaway frame: nothing sensible follows */
            s->fatal = 1;
            return FM_E_IO;
        }
    }
}

/* --- folders ------------------------------------------------------------------------ */

static int cmp_names(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

static int is_image_name(const char *n)
{
    return n[0] != '.' && (fmio__has_ext(n, ".jpg") || fmio__has_ext(n, ".jpeg") ||
                           fmio__has_ext(n, ".png") || fmio__has_ext(n, ".pgm") ||
                           fmio__has_ext(n, ".ppm"));
}

static fm_status folder_open(fmio_source *s, const char *dir, char *err, size_t err_size)
{
    DIR *d = opendir(dir);
    if (!d)
        return fmio__err(FM_E_IO, err, err_size, "%s: cannot open folder: %s", dir,
                         strerror(errno));
    int cap = 0;
    struct dirent *e;
    fm_status st = FM_OK;
    while ((e = readdir(d)) != NULL) {
        if (!is_image_name(e->d_name))
            continue;
        if (s->n_files == cap) {
            cap = cap ? cap * 2 : 64;
            char **nf = realloc(s->files, (size_t)cap * sizeof *nf);
            if (!nf) {
                st = fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", dir);
                break;
            }
            s->files = nf;
        }
        if (!(s->files[s->n_files] = fmio__join(dir, e->d_name))) {
            st = fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", dir);
            break;
        }
        s->n_files++;
    }
    closedir(d);
    if (st)
        return st;
    if (s->n_files == 0)
        return fmio__err(FM_E_IO, err, err_size,
                         "%s: folder holds no images (.jpg, .jpeg, .png, .pgm, .ppm)", dir);
    qsort(s->files, (size_t)s->n_files, sizeof *s->files, cmp_names);
    snprintf(s->desc, sizeof s->desc, "folder %s (%d images)", dir, s->n_files);
    return FM_OK;
}

static fm_status file_frame(fmio_source *s, const char *path, char *err, size_t err_size)
{
    fmio_image_free(&s->frame);
    fm_status st = fmio_image_load(path, s->want, &s->frame, err, err_size);
    if (st == FM_OK && s->want_colour) {
        fmio_image_free(&s->colour);
        st = fmio_image_load(path, 3, &s->colour, err, err_size);
    }
    if (st == FM_E_NOMEM)
        return st;
    if (st) /* a bad image is a skippable frame */
        return FM_E_PARSE;
    return FM_OK;
}

/* --- the source API ---------------------------------------------------------------- */

static fmio_source *source_new(const char *spec, const fmio_source_opts *opts)
{
    fmio_source *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    s->want = (opts && opts->want_channels == FMIO_RGB) ? 3 : 1;
    s->want_colour = opts && opts->want_colour;
    s->want_luma = opts && opts->luma_in_place;
    s->fps = (opts && opts->fps > 0) ? opts->fps : 30.0;
    snprintf(s->name, sizeof s->name, "%s", strcmp(spec, "-") == 0 ? "(stdin)" : spec);
    return s;
}

/* "yuyv:WxH:PATH": raw YUYV frames, as a YUYV camera delivers them, one
 * after another (PATH "-": stdin). Each goes through the camera's own
 * conversion (fmio__v4l2_convert), so the in-place luma is testable
 * without a camera. */
static fm_status yuyv_open(const char *spec, const fmio_source_opts *opts, fmio_source **out,
                           char *err, size_t err_size)
{
    int w = 0, h = 0, n = 0;
    if (sscanf(spec + 5, "%dx%d:%n", &w, &h, &n) != 2 || n == 0 || !spec[5 + n] || w < 1 ||
        h < 1 || w > FMIO_MAX_DIM || h > FMIO_MAX_DIM || (size_t)w * (size_t)h > FMIO_MAX_PIXELS)
        return fmio__err(FM_E_ARG, err, err_size, "%s: expected yuyv:WxH:FILE", spec);
    const char *path = spec + 5 + n;
    fmio_source *s = source_new(path, opts);
    if (!s)
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    s->kind = FMIO_SOURCE_YUYV;
    s->width = w;
    s->height = h;
    snprintf(s->desc, sizeof s->desc, "yuyv %dx%d %s", w, h, s->name);
    fm_status st = FM_OK;
    if (strcmp(path, "-") == 0) {
        s->f = stdin;
    } else if (!(s->f = fopen(path, "rb"))) {
        st = fmio__err(FM_E_IO, err, err_size, "%s: cannot open: %s", path, strerror(errno));
    } else {
        s->own_f = 1;
    }
    if (st == FM_OK && !(s->planes = malloc((size_t)w * (size_t)h * 2)))
        st = fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    if (st) {
        fmio_source_close(s);
        return st;
    }
    *out = s;
    return FM_OK;
}

/* One raw YUYV frame into s->planes, then converted as a camera's. */
static fm_status yuyv_next(fmio_source *s, char *err, size_t err_size)
{
    const size_t need = (size_t)s->width * (size_t)s->height * 2;
    size_t got = fread(s->planes, 1, need, s->f);
    if (got == 0 && feof(s->f)) {
        s->ended = 1;
        return FM_OK;
    }
    if (got < need) {
        s->ended = 1; /* a cut frame ends the stream: nothing follows it */
        if (ferror(s->f))
            return fmio__err(FM_E_IO, err, err_size, "%s: read error", s->name);
        return fmio__err(FM_E_PARSE, err, err_size, "%s: frame %ld: truncated (%zu of %zu bytes)",
                         s->name, s->index, got, need);
    }
    return fmio__v4l2_convert(s, V4L2_PIX_FMT_YUYV, 2 * s->width, s->planes, need, s->index,
                              err, err_size);
}

/* Sniff a byte stream: Y4M or MJPEG. */
static fm_status stream_open(fmio_source *s, char *err, size_t err_size)
{
    fm_status st = rd_fill(s, 10, err, err_size);
    if (st)
        return st;
    const uint8_t *b = s->buf + s->buf_pos;
    size_t n = s->buf_len - s->buf_pos;
    if (n >= 9 && memcmp(b, "YUV4MPEG2", 9) == 0) {
        s->kind = FMIO_SOURCE_Y4M;
        return y4m_open(s, err, err_size);
    }
    if (n >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) {
        s->kind = FMIO_SOURCE_MJPEG;
        snprintf(s->desc, sizeof s->desc, "mjpeg %s", s->name);
        return FM_OK;
    }
    if (n == 0)
        return fmio__err(FM_E_PARSE, err, err_size, "%s: empty input", s->name);
    return fmio__err(FM_E_UNSUPPORTED, err, err_size,
                     "%s: not a Y4M, MJPEG or image file (unknown first bytes)", s->name);
}

static int is_single_image(const uint8_t *b, size_t n)
{
    return (n >= 8 && memcmp(b, "\x89PNG\r\n\x1a\n", 8) == 0) ||
           (n >= 2 && b[0] == 'P' && (b[1] == '5' || b[1] == '6'));
}

fm_status fmio_source_open(const char *spec, const fmio_source_opts *opts, fmio_source **out,
                           char *err, size_t err_size)
{
    *out = NULL;
    if (!spec || !*spec)
        return fmio__err(FM_E_ARG, err, err_size, "no input given");
    if (strncmp(spec, "v4l2:", 5) == 0)
        return fmio_v4l2_open(spec + 5, opts, out, err, err_size);
    if (strncmp(spec, "yuyv:", 5) == 0)
        return yuyv_open(spec, opts, out, err, err_size);
    struct stat sb;
    int is_stdin = strcmp(spec, "-") == 0;
    if (!is_stdin) {
        if (stat(spec, &sb) != 0) {
            if (errno == ENOENT && strncmp(spec, "/dev/video", 10) == 0)
                return fmio_v4l2_open(spec, opts, out, err, err_size);
            return fmio__err(FM_E_IO, err, err_size, "%s: %s", spec, strerror(errno));
        }
        if (S_ISCHR(sb.st_mode))
            return fmio_v4l2_open(spec, opts, out, err, err_size);
    }
    fmio_source *s = source_new(spec, opts);
    if (!s)
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    fm_status st;
    if (!is_stdin && S_ISDIR(sb.st_mode)) {
        s->kind = FMIO_SOURCE_FOLDER;
        st = folder_open(s, spec, err, err_size);
    } else {
        if (is_stdin) {
            s->f = stdin;
        } else if (!(s->f = fopen(spec, "rb"))) {
            st = fmio__err(FM_E_IO, err, err_size, "%s: cannot open: %s", spec, strerror(errno));
            fmio_source_close(s);
            return st;
        } else {
            s->own_f = 1;
        }
        st = rd_fill(s, 10, err, err_size);
        if (st == FM_OK && !is_stdin && is_single_image(s->buf, s->buf_len)) {
            s->kind = FMIO_SOURCE_IMAGE;
            snprintf(s->desc, sizeof s->desc, "image %s", spec);
        } else if (st == FM_OK) {
            st = stream_open(s, err, err_size);
        }
    }
    if (st) {
        fmio_source_close(s);
        return st;
    }
    *out = s;
    return FM_OK;
}

fm_status fmio_source_next(fmio_source *s, fmio_frame *frame, char *err, size_t err_size)
{
    memset(frame, 0, sizeof *frame);
    if (!s)
        return fmio__err(FM_E_ARG, err, err_size, "no source");
    if (s->fatal)
        return fmio__err(FM_E_IO, err, err_size, "%s: source failed earlier", s->name);
    if (s->ended) {
        frame->eof = 1;
        frame->index = s->index;
        return FM_OK;
    }
    long index = s->index;
    fm_status st = FM_OK;
    s->jpeg = NULL; /* the last frame's bytes go with the next read */
    s->valid[0] = s->valid[1] = 0;
    s->valid[2] = s->valid[3] = -1; /* the whole frame, set below */
    switch (s->kind) {
    case FMIO_SOURCE_Y4M:
        st = y4m_next(s, err, err_size);
        break;
    case FMIO_SOURCE_MJPEG:
        st = mjpeg_next(s, err, err_size);
        break;
    case FMIO_SOURCE_FOLDER:
        if (s->index >= s->n_files) {
            s->ended = 1;
            break;
        }
        st = file_frame(s, s->files[s->index], err, err_size);
        break;
    case FMIO_SOURCE_IMAGE:
        if (s->index >= 1) {
            s->ended = 1;
            break;
        }
        st = file_frame(s, s->name, err, err_size);
        break;
    case FMIO_SOURCE_YUYV:
        st = yuyv_next(s, err, err_size);
        break;
    case FMIO_SOURCE_V4L2:
        return fmio__v4l2_next(s, frame, err, err_size);
    }
    frame->index = index;
    if (s->ended && st == FM_OK) {
        frame->eof = 1;
        return FM_OK;
    }
    s->index++;
    frame->time_s = (double)index / s->fps;
    if (st == FM_E_IO || st == FM_E_NOMEM)
        s->fatal = 1;
    if (st)
        return st == FM_E_NOMEM ? FM_E_IO : (st == FM_E_UNSUPPORTED ? FM_E_PARSE : st);
    frame->image = s->frame;
    if (s->want_colour)
        frame->colour = s->colour;
    fmio__frame_finish(s, frame);
    return FM_OK;
}

void fmio__frame_finish(const fmio_source *s, fmio_frame *frame)
{
    if (s->luma_in_place)
        frame->luma = s->luma;
    else
        fmio_image_as_fm(&s->frame, &frame->luma); /* zeroed unless gray */
    if (s->valid[2] >= s->valid[0] && s->valid[3] >= s->valid[1]) {
        memcpy(frame->valid, s->valid, sizeof frame->valid);
        return;
    }
    frame->valid[0] = frame->valid[1] = 0;
    frame->valid[2] = (s->luma_in_place ? s->luma.width : s->frame.width) - 1;
    frame->valid[3] = (s->luma_in_place ? s->luma.height : s->frame.height) - 1;
}

void fmio_source_close(fmio_source *s)
{
    if (!s)
        return;
    if (s->kind == FMIO_SOURCE_V4L2)
        fmio__v4l2_close(s);
    if (s->f && s->own_f)
        fclose(s->f);
    free(s->buf);
    free(s->planes);
    for (int i = 0; i < s->n_files; i++)
        free(s->files[i]);
    free(s->files);
    fmio_image_free(&s->frame);
    fmio_image_free(&s->colour);
    free(s);
}

fmio_source_kind fmio_source_get_kind(const fmio_source *s)
{
    return s->kind;
}

double fmio_source_fps(const fmio_source *s)
{
    return s->fps;
}

void fmio_source_size(const fmio_source *s, int *width, int *height)
{
    *width = s->width;
    *height = s->height;
}

const char *fmio_source_describe(const fmio_source *s)
{
    return s->desc;
}

/* --- writers ---------------------------------------------------------------------- */

struct fmio_y4m_writer {
    fmio_out *out; /* outfile.h */
    FILE *f;
    int width, height, colour;
    char path[512];
    uint8_t *planes;
};

fm_status fmio_y4m_writer_open(const char *path, int width, int height, int fps_num,
                               int fps_den, int colour, fmio_y4m_writer **out, char *err,
                               size_t err_size)
{
    *out = NULL;
    if (width < 1 || height < 1 || width > FMIO_MAX_DIM || height > FMIO_MAX_DIM ||
        fps_num < 1 || fps_den < 1 || (colour != 0 && colour != 1))
        return fmio__err(FM_E_ARG, err, err_size, "%s: bad Y4M size, rate or colour", path);
    fmio_y4m_writer *w = calloc(1, sizeof *w);
    size_t cw = (size_t)(width + 1) / 2, ch = (size_t)(height + 1) / 2;
    if (!w || !(w->planes = malloc((size_t)width * (size_t)height + 2 * cw * ch))) {
        free(w);
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    }
    snprintf(w->path, sizeof w->path, "%s", path);
    fm_status st = fmio_out_open(path, FMIO_OUT_STDOUT, &w->out, err, err_size);
    if (st) {
        free(w->planes);
        free(w);
        return st;
    }
    w->f = fmio_out_file(w->out);
    w->width = width;
    w->height = height;
    w->colour = colour;
    fprintf(w->f, "YUV4MPEG2 W%d H%d F%d:%d Ip A1:1 C%s XCOLORRANGE=FULL\n", width, height,
            fps_num, fps_den, colour ? "420jpeg" : "mono");
    *out = w;
    return FM_OK;
}

fm_status fmio_y4m_writer_frame(fmio_y4m_writer *w, const fmio_image *im, char *err,
                                size_t err_size)
{
    if (!w || !im || !im->data || im->width != w->width || im->height != w->height ||
        (im->channels != 1 && im->channels != 3))
        return fmio__err(FM_E_ARG, err, err_size, "%s: frame size differs from the header",
                         w ? w->path : "(null)");
    size_t n = (size_t)w->width * (size_t)w->height;
    int cw = (w->width + 1) / 2, ch = (w->height + 1) / 2;
    uint8_t *y = w->planes, *cb = y + n, *cr = cb + (size_t)cw * ch;
    if (im->channels == 1) {
        memcpy(y, im->data, n);
        memset(cb, 128, 2 * (size_t)cw * ch);
    } else {
        for (int j = 0; j < ch; j++)
            for (int i = 0; i < cw; i++) {
                int su = 0, sv = 0, k = 0;
                for (int dy = 0; dy < 2; dy++)
                    for (int dx = 0; dx < 2; dx++) {
                        int x = 2 * i + dx, yy = 2 * j + dy;
                        if (x >= w->width || yy >= w->height)
                            continue;
                        const uint8_t *p = im->data + 3 * ((size_t)yy * w->width + x);
                        uint8_t Y, U, V;
                        fmio_rgb_to_ycc(p[0], p[1], p[2], &Y, &U, &V);
                        y[(size_t)yy * w->width + x] = Y;
                        su += U;
                        sv += V;
                        k++;
                    }
                cb[(size_t)j * cw + i] = (uint8_t)((su + k / 2) / k);
                cr[(size_t)j * cw + i] = (uint8_t)((sv + k / 2) / k);
            }
    }
    size_t total = w->colour ? n + 2 * (size_t)cw * ch : n;
    fputs("FRAME\n", w->f);
    if (fwrite(w->planes, 1, total, w->f) != total)
        return fmio__err(FM_E_IO, err, err_size, "%s: write error: %s", w->path,
                         strerror(errno));
    return FM_OK;
}

fm_status fmio_y4m_writer_close(fmio_y4m_writer *w, char *err, size_t err_size)
{
    if (!w)
        return FM_OK;
    fm_status st = fmio_out_commit(w->out, err, err_size);
    free(w->planes);
    free(w);
    return st;
}

void fmio_y4m_writer_discard(fmio_y4m_writer *w)
{
    if (!w)
        return;
    fmio_out_discard(w->out);
    free(w->planes);
    free(w);
}

struct fmio_mjpeg_writer {
    fmio_out *out; /* outfile.h */
    FILE *f;
    int quality;
    char path[512];
};

fm_status fmio_mjpeg_writer_open(const char *path, int quality, fmio_mjpeg_writer **out,
                                 char *err, size_t err_size)
{
    *out = NULL;
    if (quality < 1 || quality > 100)
        return fmio__err(FM_E_ARG, err, err_size, "%s: bad JPEG quality %d", path, quality);
    fmio_mjpeg_writer *w = calloc(1, sizeof *w);
    if (!w)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    snprintf(w->path, sizeof w->path, "%s", path);
    w->quality = quality;
    fm_status st = fmio_out_open(path, FMIO_OUT_STDOUT, &w->out, err, err_size);
    if (st) {
        free(w);
        return st;
    }
    w->f = fmio_out_file(w->out);
    *out = w;
    return FM_OK;
}

fm_status fmio_mjpeg_writer_frame(fmio_mjpeg_writer *w, const fmio_image *im, char *err,
                                  size_t err_size)
{
    uint8_t *buf;
    size_t len;
    fm_status st = fmio_jpeg_encode(im, w->quality, &buf, &len, err, err_size);
    if (st)
        return st;
    size_t wrote = fwrite(buf, 1, len, w->f);
    free(buf);
    if (wrote != len)
        return fmio__err(FM_E_IO, err, err_size, "%s: write error: %s", w->path,
                         strerror(errno));
    return FM_OK;
}

fm_status fmio_mjpeg_writer_close(fmio_mjpeg_writer *w, char *err, size_t err_size)
{
    if (!w)
        return FM_OK;
    fm_status st = fmio_out_commit(w->out, err, err_size);
    free(w);
    return st;
}
