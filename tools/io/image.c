/*
 * image.c - owned images: JPEG (libjpeg), PNG (libpng) and PGM/PPM decoding
 * and encoding.
 *
 * libjpeg and libpng report errors by longjmp. Each decoder keeps its own
 * error manager and jmp_buf in a context struct that belongs to the caller
 * of the function doing the setjmp, so everything the longjmp must see
 * (allocations, library objects) lives outside that function's frame; the
 * jump never leaves this file.
 */
#include <errno.h>
#include <limits.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <jpeglib.h>
#include <jerror.h>
#include <png.h>

#include "image.h"
#include "io_internal.h"
#include "outfile.h"

#define NAME(n) ((n) ? (n) : "(memory)")

static int size_ok(long w, long h)
{
    return w >= 1 && h >= 1 && w <= FMIO_MAX_DIM && h <= FMIO_MAX_DIM &&
           (size_t)w * (size_t)h <= FMIO_MAX_PIXELS;
}

fm_status fmio_image_alloc(fmio_image *im, int width, int height, int channels, char *err,
                           size_t err_size)
{
    memset(im, 0, sizeof *im);
    if (!size_ok(width, height) || (channels != 1 && channels != 3))
        return fmio__err(FM_E_ARG, err, err_size, "bad image size %dx%dx%d", width, height,
                         channels);
    im->data = fmio__alloc2((size_t)width * (size_t)height, (size_t)channels);
    if (!im->data)
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory for a %dx%d image", width,
                         height);
    im->width = width;
    im->height = height;
    im->channels = channels;
    return FM_OK;
}

void fmio_image_free(fmio_image *im)
{
    if (!im)
        return;
    free(im->data);
    memset(im, 0, sizeof *im);
}

/* Keep im's buffer when it already has this shape, else reallocate. */
static fm_status image_reshape(fmio_image *im, int w, int h, int ch, char *err, size_t err_size)
{
    if (im->data && im->width == w && im->height == h && im->channels == ch)
        return FM_OK;
    fmio_image_free(im);
    return fmio_image_alloc(im, w, h, ch, err, err_size);
}

fm_status fmio_image_as_fm(const fmio_image *im, fm_image *out)
{
    memset(out, 0, sizeof *out);
    if (!im || !im->data || im->channels != 1 || im->width < 1 || im->height < 1)
        return FM_E_IMAGE;
    out->data = im->data;
    out->width = im->width;
    out->height = im->height;
    out->stride = im->width;
    out->pixel_step = 1;
    return FM_OK;
}

static uint8_t luma(const uint8_t *p)
{
    return (uint8_t)((77 * p[0] + 150 * p[1] + 29 * p[2] + 128) >> 8);
}

fm_status fmio_image_convert(const fmio_image *in, int channels, fmio_image *out, char *err,
                             size_t err_size)
{
    if (!in || !in->data || in == out || (channels != 1 && channels != 3))
        return fmio__err(FM_E_ARG, err, err_size, "image convert: bad arguments");
    fmio_image_free(out);
    fm_status st = fmio_image_alloc(out, in->width, in->height, channels, err, err_size);
    if (st)
        return st;
    size_t n = (size_t)in->width * (size_t)in->height;
    if (in->channels == channels) {
        memcpy(out->data, in->data, n * (size_t)channels);
    } else if (channels == 1) {
        for (size_t i = 0; i < n; i++)
            out->data[i] = luma(in->data + 3 * i);
    } else {
        for (size_t i = 0; i < n; i++)
            out->data[3 * i] = out->data[3 * i + 1] = out->data[3 * i + 2] = in->data[i];
    }
    return FM_OK;
}

/* --- JPEG ----------------------------------------------------------------- */

typedef struct jpeg_err {
    struct jpeg_error_mgr pub;
    jmp_buf jb;
    char msg[JMSG_LENGTH_MAX];
} jpeg_err;

static void jpeg_on_error(j_common_ptr c)
{
    jpeg_err *e = (jpeg_err *)c->err;
    (*c->err->format_message)(c, e->msg);
    longjmp(e->jb, 1);
}

/* Corrupt-data warnings (e.g. "Premature end of JPEG file") are errors here:
 * a damaged frame must be reported, not returned half gray. Extraneous bytes
 * before a marker are common in webcam streams and harmless. */
static void jpeg_on_message(j_common_ptr c, int level)
{
    if (level >= 0)
        return;
    if (c->err->msg_code == JWRN_EXTRANEOUS_DATA) {
        c->err->num_warnings++;
        return;
    }
    jpeg_on_error(c);
}

typedef struct jdec_ctx {
    struct jpeg_decompress_struct cinfo;
    jpeg_err jerr;
    int created;
} jdec_ctx;

/* Clamp box (x0, y0, x1, y1, inclusive) to a w x h frame; 0 when nothing of
 * it is inside. */
static int box_clamp(const int *box, int w, int h, int out[4])
{
    out[0] = box[0] < 0 ? 0 : box[0];
    out[1] = box[1] < 0 ? 0 : box[1];
    out[2] = box[2] > w - 1 ? w - 1 : box[2];
    out[3] = box[3] > h - 1 ? h - 1 : box[3];
    return out[0] <= out[2] && out[1] <= out[3];
}

/* The rows of the current output pass from the scanline it stands at up to
 * and including row last into out (crop: output_width pixels from column
 * x0 of each row). */
static int jpeg_read_rows(struct jpeg_decompress_struct *ci, fmio_image *out, int x0, int ch,
                          JDIMENSION last)
{
    while (ci->output_scanline <= last) {
        JSAMPROW row = out->data + ((size_t)ci->output_scanline * (size_t)out->width + (size_t)x0) *
                                       (size_t)ch;
        if (jpeg_read_scanlines(ci, &row, 1) != 1)
            return 0;
    }
    return 1;
}

/* One JPEG into out; with crop (gray output only, out already an image of
 * the frame's size) only the rows crop[1]..crop[3] and the iMCU columns
 * over crop[0]..crop[2], the box decoded into got. */
static fm_status jpeg_decode_inner(jdec_ctx *c, const uint8_t *buf, size_t len, int want,
                                   const char *name, const int *crop, fmio_image *out, int got[4],
                                   char *err, size_t err_size)
{
    c->cinfo.err = jpeg_std_error(&c->jerr.pub);
    c->jerr.pub.error_exit = jpeg_on_error;
    c->jerr.pub.emit_message = jpeg_on_message;
    if (setjmp(c->jerr.jb))
        return fmio__err(FM_E_PARSE, err, err_size, "%s: JPEG: %s", NAME(name), c->jerr.msg);
    jpeg_create_decompress(&c->cinfo);
    c->created = 1;
    jpeg_mem_src(&c->cinfo, buf, (unsigned long)len);
    jpeg_read_header(&c->cinfo, TRUE);
    if (!size_ok((long)c->cinfo.image_width, (long)c->cinfo.image_height))
        return fmio__err(FM_E_PARSE, err, err_size, "%s: JPEG: bad size %ux%u", NAME(name),
                         (unsigned)c->cinfo.image_width, (unsigned)c->cinfo.image_height);
    J_COLOR_SPACE in = c->cinfo.jpeg_color_space;
    if (in == JCS_CMYK || in == JCS_YCCK)
        return fmio__err(FM_E_UNSUPPORTED, err, err_size, "%s: JPEG: CMYK is not supported",
                         NAME(name));
    int ch = want == FMIO_RGB ? 3 : want == FMIO_GRAY ? 1 : (in == JCS_GRAYSCALE ? 1 : 3);
    c->cinfo.out_color_space = ch == 1 ? JCS_GRAYSCALE : JCS_RGB;
    jpeg_start_decompress(&c->cinfo);
    if ((int)c->cinfo.output_components != ch)
        return fmio__err(FM_E_PARSE, err, err_size, "%s: JPEG: unexpected component count",
                         NAME(name));
    const int w = (int)c->cinfo.output_width, h = (int)c->cinfo.output_height;
    int box[4] = {0, 0, w - 1, h - 1};
    /* a crop needs the earlier frame's image of the same size around it;
     * a box with nothing inside the frame decodes it all */
    const int cropped = crop && ch == 1 && out->data && out->width == w && out->height == h &&
                        out->channels == 1 && box_clamp(crop, w, h, box) &&
                        (box[0] > 0 || box[1] > 0 || box[2] < w - 1 || box[3] < h - 1);
    if (!cropped) {
        box[0] = box[1] = 0;
        box[2] = w - 1;
        box[3] = h - 1;
    }
    fm_status st = image_reshape(out, w, h, ch, err, err_size);
    if (st)
        return st;
    int x0 = 0;
    if (cropped && (box[0] > 0 || box[2] < w - 1)) {
        /* widened by libjpeg to whole iMCU columns */
        JDIMENSION xo = (JDIMENSION)box[0], cw = (JDIMENSION)(box[2] - box[0] + 1);
        jpeg_crop_scanline(&c->cinfo, &xo, &cw);
        box[0] = x0 = (int)xo;
        box[2] = (int)(xo + cw) - 1;
    }
    /* Rows above the box are skipped (their entropy-coded data is still
     * read: it is sequential), so damage there is found as in a full
     * decode. Below the box, libjpeg would stop at once when asked to skip
     * to the end; skipping to the last row and reading that one instead
     * reads the rest of the data too, so a frame damaged below the face
     * fails as its full decode does (bench/bench_fmtrack.c: 0.12 M of the
     * crop path's 6.6 M instructions per frame; the rows above the box cost
     * far more, and cannot be avoided: docs/fmtrack.md) */
    if (box[1] > 0 && jpeg_skip_scanlines(&c->cinfo, (JDIMENSION)box[1]) != (JDIMENSION)box[1])
        return fmio__err(FM_E_PARSE, err, err_size, "%s: JPEG: truncated data", NAME(name));
    int ok = jpeg_read_rows(&c->cinfo, out, x0, ch, (JDIMENSION)box[3]);
    if (ok && box[3] < h - 2) {
        JDIMENSION n = (JDIMENSION)(h - 2 - box[3]);
        ok = jpeg_skip_scanlines(&c->cinfo, n) == n;
    }
    if (ok)
        ok = jpeg_read_rows(&c->cinfo, out, x0, ch, (JDIMENSION)(h - 1));
    if (!ok)
        return fmio__err(FM_E_PARSE, err, err_size, "%s: JPEG: truncated data", NAME(name));
    jpeg_finish_decompress(&c->cinfo);
    if (got)
        memcpy(got, box, sizeof box);
    return FM_OK;
}

static fm_status jpeg_decode_any(const uint8_t *buf, size_t len, int want_channels,
                                 const char *name, const int *crop, fmio_image *out, int got[4],
                                 char *err, size_t err_size)
{
    if (!buf || len < 4 || len > ULONG_MAX) {
        fmio_image_free(out);
        return fmio__err(FM_E_PARSE, err, err_size, "%s: JPEG: truncated data", NAME(name));
    }
    jdec_ctx *c = calloc(1, sizeof *c);
    if (!c)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", NAME(name));
    fm_status st =
        jpeg_decode_inner(c, buf, len, want_channels, name, crop, out, got, err, err_size);
    if (c->created)
        jpeg_destroy_decompress(&c->cinfo);
    free(c);
    if (st)
        fmio_image_free(out);
    return st;
}

fm_status fmio_jpeg_decode(const uint8_t *buf, size_t len, int want_channels, const char *name,
                           fmio_image *out, char *err, size_t err_size)
{
    return jpeg_decode_any(buf, len, want_channels, name, NULL, out, NULL, err, err_size);
}

fm_status fmio_jpeg_decode_crop(const uint8_t *buf, size_t len, const int crop[4],
                                const char *name, fmio_image *out, int got[4], char *err,
                                size_t err_size)
{
    return jpeg_decode_any(buf, len, FMIO_GRAY, name, crop, out, got, err, err_size);
}

typedef struct jenc_ctx {
    struct jpeg_compress_struct cinfo;
    jpeg_err jerr;
    int created;
    unsigned char *mem;
    unsigned long mem_len;
} jenc_ctx;

static fm_status jpeg_encode_inner(jenc_ctx *c, const fmio_image *im, int quality, char *err,
                                   size_t err_size)
{
    c->cinfo.err = jpeg_std_error(&c->jerr.pub);
    c->jerr.pub.error_exit = jpeg_on_error;
    if (setjmp(c->jerr.jb))
        return fmio__err(FM_E_IO, err, err_size, "JPEG encoder: %s", c->jerr.msg);
    jpeg_create_compress(&c->cinfo);
    c->created = 1;
    jpeg_mem_dest(&c->cinfo, &c->mem, &c->mem_len);
    c->cinfo.image_width = (JDIMENSION)im->width;
    c->cinfo.image_height = (JDIMENSION)im->height;
    c->cinfo.input_components = im->channels;
    c->cinfo.in_color_space = im->channels == 1 ? JCS_GRAYSCALE : JCS_RGB;
    jpeg_set_defaults(&c->cinfo);
    jpeg_set_quality(&c->cinfo, quality, TRUE);
    jpeg_start_compress(&c->cinfo, TRUE);
    size_t stride = (size_t)im->width * (size_t)im->channels;
    while (c->cinfo.next_scanline < c->cinfo.image_height) {
        JSAMPROW row = im->data + (size_t)c->cinfo.next_scanline * stride;
        jpeg_write_scanlines(&c->cinfo, &row, 1);
    }
    jpeg_finish_compress(&c->cinfo);
    return FM_OK;
}

static int image_valid(const fmio_image *im)
{
    return im && im->data && (im->channels == 1 || im->channels == 3) &&
           size_ok(im->width, im->height);
}

fm_status fmio_jpeg_encode(const fmio_image *im, int quality, uint8_t **buf, size_t *len,
                           char *err, size_t err_size)
{
    *buf = NULL;
    *len = 0;
    if (!image_valid(im) || quality < 1 || quality > 100)
        return fmio__err(FM_E_ARG, err, err_size, "JPEG encoder: bad image or quality %d",
                         quality);
    jenc_ctx *c = calloc(1, sizeof *c);
    if (!c)
        return fmio__err(FM_E_NOMEM, err, err_size, "JPEG encoder: out of memory");
    fm_status st = jpeg_encode_inner(c, im, quality, err, err_size);
    if (c->created)
        jpeg_destroy_compress(&c->cinfo);
    if (st == FM_OK) {
        *buf = c->mem;
        *len = c->mem_len;
    } else {
        free(c->mem);
    }
    free(c);
    return st;
}

/* --- PNG ------------------------------------------------------------------ */

typedef struct png_ctx {
    png_structp png;
    png_infop info;
    int is_write;
    char msg[256];
    const uint8_t *src; /* reading from memory */
    size_t src_len, src_pos;
    png_bytep *rows;
    fmio_out *out; /* writing (outfile.h) */
} png_ctx;

static void png_on_error(png_structp png, png_const_charp msg)
{
    png_ctx *c = png_get_error_ptr(png);
    snprintf(c->msg, sizeof c->msg, "%s", msg ? msg : "error");
    png_longjmp(png, 1);
}

static void png_on_warning(png_structp png, png_const_charp msg)
{
    (void)png;
    (void)msg;
}

static void png_mem_read(png_structp png, png_bytep data, png_size_t n)
{
    png_ctx *c = png_get_io_ptr(png);
    if (n > c->src_len - c->src_pos)
        png_error(png, "truncated data");
    memcpy(data, c->src + c->src_pos, n);
    c->src_pos += n;
}

static fm_status png_decode_inner(png_ctx *c, int want, const char *name, fmio_image *out,
                                  char *err, size_t err_size)
{
    c->png = png_create_read_struct(PNG_LIBPNG_VER_STRING, c, png_on_error, png_on_warning);
    if (!c->png || !(c->info = png_create_info_struct(c->png)))
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", NAME(name));
    if (setjmp(png_jmpbuf(c->png)))
        return fmio__err(FM_E_PARSE, err, err_size, "%s: PNG: %s", NAME(name), c->msg);
    png_set_read_fn(c->png, c, png_mem_read);
    png_set_user_limits(c->png, FMIO_MAX_DIM, FMIO_MAX_DIM);
    png_read_info(c->png, c->info);
    png_uint_32 w = png_get_image_width(c->png, c->info);
    png_uint_32 h = png_get_image_height(c->png, c->info);
    if (!size_ok((long)w, (long)h))
        return fmio__err(FM_E_PARSE, err, err_size, "%s: PNG: bad size %ux%u", NAME(name),
                         (unsigned)w, (unsigned)h);
    int type = png_get_color_type(c->png, c->info);
    png_set_expand(c->png);
    png_set_strip_16(c->png);
    png_set_strip_alpha(c->png);
    png_set_packing(c->png);
    int colour = (type & PNG_COLOR_MASK_COLOR) != 0;
    int ch = want == FMIO_RGB ? 3 : want == FMIO_GRAY ? 1 : (colour ? 3 : 1);
    if (ch == 1 && colour)
        png_set_rgb_to_gray_fixed(c->png, 1, -1, -1);
    if (ch == 3 && !colour)
        png_set_gray_to_rgb(c->png);
    png_set_interlace_handling(c->png);
    png_read_update_info(c->png, c->info);
    if ((int)png_get_channels(c->png, c->info) != ch ||
        png_get_bit_depth(c->png, c->info) != 8)
        return fmio__err(FM_E_UNSUPPORTED, err, err_size, "%s: PNG: unsupported pixel layout",
                         NAME(name));
    fm_status st = image_reshape(out, (int)w, (int)h, ch, err, err_size);
    if (st)
        return st;
    c->rows = fmio__alloc2(h, sizeof *c->rows);
    if (!c->rows)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", NAME(name));
    for (png_uint_32 y = 0; y < h; y++)
        c->rows[y] = out->data + (size_t)y * w * (size_t)ch;
    png_read_image(c->png, c->rows);
    png_read_end(c->png, NULL);
    return FM_OK;
}

static fm_status png_decode(const uint8_t *buf, size_t len, int want, const char *name,
                            fmio_image *out, char *err, size_t err_size)
{
    png_ctx *c = calloc(1, sizeof *c);
    if (!c)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", NAME(name));
    c->src = buf;
    c->src_len = len;
    fm_status st = png_decode_inner(c, want, name, out, err, err_size);
    if (c->png)
        png_destroy_read_struct(&c->png, c->info ? &c->info : NULL, NULL);
    free(c->rows);
    free(c);
    if (st)
        fmio_image_free(out);
    return st;
}

static fm_status png_save_inner(png_ctx *c, const char *path, const fmio_image *im, char *err,
                                size_t err_size)
{
    fm_status st = fmio_out_open(path, 0, &c->out, err, err_size);
    if (st)
        return st;
    c->png = png_create_write_struct(PNG_LIBPNG_VER_STRING, c, png_on_error, png_on_warning);
    if (!c->png || !(c->info = png_create_info_struct(c->png)))
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    if (setjmp(png_jmpbuf(c->png)))
        return fmio__err(FM_E_IO, err, err_size, "%s: PNG: %s", path, c->msg);
    png_init_io(c->png, fmio_out_file(c->out));
    png_set_IHDR(c->png, c->info, (png_uint_32)im->width, (png_uint_32)im->height, 8,
                 im->channels == 1 ? PNG_COLOR_TYPE_GRAY : PNG_COLOR_TYPE_RGB,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(c->png, c->info);
    size_t stride = (size_t)im->width * (size_t)im->channels;
    for (int y = 0; y < im->height; y++)
        png_write_row(c->png, im->data + (size_t)y * stride);
    png_write_end(c->png, NULL);
    return FM_OK;
}

fm_status fmio_image_save_png(const char *path, const fmio_image *im, char *err, size_t err_size)
{
    if (!image_valid(im))
        return fmio__err(FM_E_ARG, err, err_size, "%s: invalid image", path);
    png_ctx *c = calloc(1, sizeof *c);
    if (!c)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    c->is_write = 1;
    fm_status st = png_save_inner(c, path, im, err, err_size);
    if (c->png)
        png_destroy_write_struct(&c->png, c->info ? &c->info : NULL);
    if (st == FM_OK)
        st = fmio_out_commit(c->out, err, err_size);
    else
        fmio_out_discard(c->out);
    free(c);
    return st;
}

/* --- PGM / PPM -------------------------------------------------------------- */

/* Parse one header number at *pos, skipping whitespace and # comments. */
static int pnm_number(const uint8_t *buf, size_t len, size_t *pos, long *val)
{
    size_t p = *pos;
    for (;;) {
        while (p < len && (buf[p] == ' ' || buf[p] == '\t' || buf[p] == '\n' || buf[p] == '\r'))
            p++;
        if (p < len && buf[p] == '#') {
            while (p < len && buf[p] != '\n')
                p++;
            continue;
        }
        break;
    }
    if (p >= len || buf[p] < '0' || buf[p] > '9')
        return 0;
    long v = 0;
    while (p < len && buf[p] >= '0' && buf[p] <= '9') {
        if (v > 100000000L)
            return 0;
        v = v * 10 + (buf[p] - '0');
        p++;
    }
    *val = v;
    *pos = p;
    return 1;
}

static fm_status pnm_decode(const uint8_t *buf, size_t len, int want, const char *name,
                            fmio_image *out, char *err, size_t err_size)
{
    int file_ch = buf[1] == '5' ? 1 : 3;
    size_t pos = 2;
    long w, h, maxval;
    if (!pnm_number(buf, len, &pos, &w) || !pnm_number(buf, len, &pos, &h) ||
        !pnm_number(buf, len, &pos, &maxval) || pos >= len ||
        !(buf[pos] == ' ' || buf[pos] == '\t' || buf[pos] == '\n' || buf[pos] == '\r'))
        return fmio__err(FM_E_PARSE, err, err_size, "%s: PNM: bad or truncated header",
                         NAME(name));
    pos++;
    if (!size_ok(w, h))
        return fmio__err(FM_E_PARSE, err, err_size, "%s: PNM: bad size %ldx%ld", NAME(name), w,
                         h);
    if (maxval != 255)
        return fmio__err(FM_E_UNSUPPORTED, err, err_size,
                         "%s: PNM: maxval %ld is not supported (only 255)", NAME(name), maxval);
    size_t need = (size_t)w * (size_t)h * (size_t)file_ch;
    if (len - pos < need)
        return fmio__err(FM_E_PARSE, err, err_size,
                         "%s: PNM: truncated pixel data (%zu of %zu bytes)", NAME(name),
                         len - pos, need);
    int ch = want == 0 ? file_ch : want;
    fmio_image_free(out);
    fm_status st = fmio_image_alloc(out, (int)w, (int)h, ch, err, err_size);
    if (st)
        return st;
    fmio_image view = {(int)w, (int)h, file_ch, (uint8_t *)(buf + pos)};
    if (ch == file_ch) {
        memcpy(out->data, buf + pos, need);
        return FM_OK;
    }
    fmio_image tmp = {0, 0, 0, NULL};
    st = fmio_image_convert(&view, ch, &tmp, err, err_size);
    fmio_image_free(out);
    *out = tmp;
    return st;
}

static fm_status pnm_save(const char *path, const fmio_image *im, char *err, size_t err_size)
{
    if (!image_valid(im))
        return fmio__err(FM_E_ARG, err, err_size, "%s: invalid image", path);
    fmio_out *o;
    fm_status st = fmio_out_open(path, 0, &o, err, err_size);
    if (st)
        return st;
    FILE *f = fmio_out_file(o);
    size_t n = (size_t)im->width * (size_t)im->height * (size_t)im->channels;
    fprintf(f, "P%c\n%d %d\n255\n", im->channels == 1 ? '5' : '6', im->width, im->height);
    fwrite(im->data, 1, n, f);
    return fmio_out_commit(o, err, err_size);
}

fm_status fmio_image_save_pnm(const char *path, const fmio_image *im, char *err, size_t err_size)
{
    return pnm_save(path, im, err, err_size);
}

/* --- dispatch ----------------------------------------------------------------- */

fm_status fmio_image_decode(const uint8_t *buf, size_t len, int want_channels, const char *name,
                            fmio_image *out, char *err, size_t err_size)
{
    static const uint8_t png_sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    memset(out, 0, sizeof *out);
    if (want_channels != 0 && want_channels != 1 && want_channels != 3)
        return fmio__err(FM_E_ARG, err, err_size, "%s: bad channel request %d", NAME(name),
                         want_channels);
    if (!buf || len < 3)
        return fmio__err(FM_E_PARSE, err, err_size, "%s: empty or truncated image file",
                         NAME(name));
    if (buf[0] == 0xFF && buf[1] == 0xD8 && buf[2] == 0xFF)
        return fmio_jpeg_decode(buf, len, want_channels, name, out, err, err_size);
    if (len >= 8 && memcmp(buf, png_sig, 8) == 0)
        return png_decode(buf, len, want_channels, name, out, err, err_size);
    if (buf[0] == 'P' && (buf[1] == '5' || buf[1] == '6'))
        return pnm_decode(buf, len, want_channels, name, out, err, err_size);
    return fmio__err(FM_E_UNSUPPORTED, err, err_size,
                     "%s: not a JPEG, PNG, PGM (P5) or PPM (P6) image", NAME(name));
}

fm_status fmio_image_load(const char *path, int want_channels, fmio_image *out, char *err,
                          size_t err_size)
{
    memset(out, 0, sizeof *out);
    uint8_t *buf;
    size_t len;
    fm_status st = fmio_read_file(path, (size_t)1 << 30, &buf, &len, err, err_size);
    if (st)
        return st;
    st = fmio_image_decode(buf, len, want_channels, path, out, err, err_size);
    free(buf);
    return st;
}

fm_status fmio_image_save_jpeg(const char *path, const fmio_image *im, int quality, char *err,
                               size_t err_size)
{
    uint8_t *buf;
    size_t len;
    fm_status st = fmio_jpeg_encode(im, quality, &buf, &len, err, err_size);
    if (st) {
        char tmp[256];
        snprintf(tmp, sizeof tmp, "%s", err && err_size ? err : "");
        return fmio__err(st, err, err_size, "%s: %s", path, tmp);
    }
    fmio_out *o;
    st = fmio_out_open(path, 0, &o, err, err_size);
    if (st == FM_OK) {
        fwrite(buf, 1, len, fmio_out_file(o));
        st = fmio_out_commit(o, err, err_size);
    }
    free(buf);
    return st;
}

fm_status fmio_image_save(const char *path, const fmio_image *im, char *err, size_t err_size)
{
    if (fmio__has_ext(path, ".png"))
        return fmio_image_save_png(path, im, err, err_size);
    if (fmio__has_ext(path, ".pgm") || fmio__has_ext(path, ".ppm") ||
        fmio__has_ext(path, ".pnm"))
        return fmio_image_save_pnm(path, im, err, err_size);
    if (fmio__has_ext(path, ".jpg") || fmio__has_ext(path, ".jpeg"))
        return fmio_image_save_jpeg(path, im, 90, err, err_size);
    return fmio__err(FM_E_ARG, err, err_size,
                     "%s: unknown image extension (use .png, .pgm, .ppm or .jpg)", path);
}
