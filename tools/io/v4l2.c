/*
 * v4l2.c - a V4L2 camera as a frame source, through libv4l2: QUERYCAP,
 * prefer MJPEG (decoded straight to gray by libjpeg) else YUYV (the Y bytes),
 * with YU12 and GREY as fallbacks; S_FMT / S_PARM for --size / --fps; mmap
 * streaming. Errors say what is wrong: no such device, busy, not a capture
 * device, no usable format, unplugged mid-stream.
 */
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/select.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <unistd.h>

#include <libv4l2.h>
#include <linux/videodev2.h>

#include "io_internal.h"
#include "source_internal.h"

#define N_BUFFERS 4
#define FRAME_TIMEOUT_S 5

struct fmio__v4l2 {
    int fd;
    uint32_t pixfmt;
    int bytesperline;
    int streaming;
    int n_bufs;
    void *start[N_BUFFERS];
    size_t length[N_BUFFERS];
    int have_t0;
    double t0;
    /* the last dequeued buffer, given back to the driver at the next call:
     * its bytes stay valid for the frame handed out (the YUYV luma read in
     * place, fmio_source_refill's second decode) */
    int held;
    struct v4l2_buffer held_buf;
};

static int xioctl(int fd, unsigned long req, void *arg)
{
    int r;
    do
        r = v4l2_ioctl(fd, req, arg);
    while (r == -1 && errno == EINTR);
    return r;
}

static void fourcc_str(uint32_t f, char out[5])
{
    for (int i = 0; i < 4; i++) {
        char c = (char)((f >> (8 * i)) & 0xFF);
        out[i] = (c >= 32 && c < 127) ? c : '?';
    }
    out[4] = '\0';
}

static int format_rank(uint32_t f)
{
    switch (f) {
    case V4L2_PIX_FMT_MJPEG:
    case V4L2_PIX_FMT_JPEG:
        return 4;
    case V4L2_PIX_FMT_YUYV:
        return 3;
    case V4L2_PIX_FMT_YUV420:
        return 2;
    case V4L2_PIX_FMT_GREY:
        return 1;
    default:
        return 0;
    }
}

/* A setup ioctl failed: busy and unplugged get their own words. */
static fm_status ioctl_failed(const char *dev, const char *what, int e, char *err,
                              size_t err_size)
{
    if (e == EBUSY)
        return fmio__err(FM_E_IO, err, err_size,
                         "%s: device is busy (another program is using the camera; %s)", dev,
                         what);
    if (e == ENODEV)
        return fmio__err(FM_E_IO, err, err_size, "%s: device disconnected (%s)", dev, what);
    return fmio__err(FM_E_UNSUPPORTED, err, err_size, "%s: %s: %s", dev, what, strerror(e));
}

static fm_status cam_setup(fmio_source *s, fmio__v4l2 *c, const char *dev,
                           const fmio_source_opts *opts, char *err, size_t err_size)
{
    struct v4l2_capability cap;
    memset(&cap, 0, sizeof cap);
    if (xioctl(c->fd, VIDIOC_QUERYCAP, &cap) == -1)
        return fmio__err(FM_E_UNSUPPORTED, err, err_size, "%s: VIDIOC_QUERYCAP: %s", dev,
                         strerror(errno));
    uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE))
        return fmio__err(FM_E_UNSUPPORTED, err, err_size,
                         "%s: '%s' is not a video capture device (a webcam often has a second "
                         "node for metadata: try the other /dev/videoN)",
                         dev, (const char *)cap.card);
    if (!(caps & V4L2_CAP_STREAMING))
        return fmio__err(FM_E_UNSUPPORTED, err, err_size,
                         "%s: '%s' does not support streaming I/O", dev, (const char *)cap.card);

    /* Pick the best format offered. */
    uint32_t best = 0;
    int best_rank = 0;
    char offered[256] = "";
    for (uint32_t i = 0; i < 64; i++) {
        struct v4l2_fmtdesc fd;
        memset(&fd, 0, sizeof fd);
        fd.index = i;
        fd.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        if (xioctl(c->fd, VIDIOC_ENUM_FMT, &fd) == -1)
            break;
        char cc[5];
        fourcc_str(fd.pixelformat, cc);
        size_t l = strlen(offered);
        snprintf(offered + l, sizeof offered - l, "%s%s", l ? " " : "", cc);
        if (format_rank(fd.pixelformat) > best_rank) {
            best_rank = format_rank(fd.pixelformat);
            best = fd.pixelformat;
        }
    }
    if (!best)
        return fmio__err(FM_E_UNSUPPORTED, err, err_size,
                         "%s: no usable pixel format (offers: %s; need MJPG, YUYV, YU12 or GREY)",
                         dev, offered[0] ? offered : "none");

    struct v4l2_format fmt;
    memset(&fmt, 0, sizeof fmt);
    fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(c->fd, VIDIOC_G_FMT, &fmt) == -1)
        return fmio__err(FM_E_IO, err, err_size, "%s: VIDIOC_G_FMT: %s", dev, strerror(errno));
    fmt.fmt.pix.pixelformat = best;
    if (opts && opts->width > 0 && opts->height > 0) {
        fmt.fmt.pix.width = (uint32_t)opts->width;
        fmt.fmt.pix.height = (uint32_t)opts->height;
    }
    fmt.fmt.pix.field = V4L2_FIELD_ANY;
    if (xioctl(c->fd, VIDIOC_S_FMT, &fmt) == -1)
        return ioctl_failed(dev, "VIDIOC_S_FMT", errno, err, err_size);
    if (format_rank(fmt.fmt.pix.pixelformat) == 0)
        return fmio__err(FM_E_UNSUPPORTED, err, err_size, "%s: driver changed the format",
                         dev);
    c->pixfmt = fmt.fmt.pix.pixelformat;
    int w = (int)fmt.fmt.pix.width, h = (int)fmt.fmt.pix.height;
    if (w < 1 || h < 1 || w > FMIO_MAX_DIM || h > FMIO_MAX_DIM)
        return fmio__err(FM_E_UNSUPPORTED, err, err_size, "%s: bad frame size %dx%d", dev, w, h);
    c->bytesperline = (int)fmt.fmt.pix.bytesperline;
    int min_bpl = c->pixfmt == V4L2_PIX_FMT_YUYV ? 2 * w : w;
    if (c->bytesperline < min_bpl)
        c->bytesperline = min_bpl;
    s->width = w;
    s->height = h;

    if (opts && opts->fps > 0) {
        struct v4l2_streamparm parm;
        memset(&parm, 0, sizeof parm);
        parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        parm.parm.capture.timeperframe.numerator = 1000;
        parm.parm.capture.timeperframe.denominator = (uint32_t)(opts->fps * 1000.0 + 0.5);
        xioctl(c->fd, VIDIOC_S_PARM, &parm); /* a request: the granted rate is read below */
    }
    struct v4l2_streamparm got;
    memset(&got, 0, sizeof got);
    got.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(c->fd, VIDIOC_G_PARM, &got) == 0 && got.parm.capture.timeperframe.numerator > 0 &&
        got.parm.capture.timeperframe.denominator > 0)
        s->fps = (double)got.parm.capture.timeperframe.denominator /
                 got.parm.capture.timeperframe.numerator;

    struct v4l2_requestbuffers req;
    memset(&req, 0, sizeof req);
    req.count = N_BUFFERS;
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    if (xioctl(c->fd, VIDIOC_REQBUFS, &req) == -1)
        return ioctl_failed(dev, "VIDIOC_REQBUFS", errno, err, err_size);
    if (req.count < 1)
        return fmio__err(FM_E_UNSUPPORTED, err, err_size, "%s: no mmap streaming buffers", dev);
    c->n_bufs = req.count > N_BUFFERS ? N_BUFFERS : (int)req.count;
    for (int i = 0; i < c->n_bufs; i++) {
        struct v4l2_buffer b;
        memset(&b, 0, sizeof b);
        b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        b.memory = V4L2_MEMORY_MMAP;
        b.index = (uint32_t)i;
        if (xioctl(c->fd, VIDIOC_QUERYBUF, &b) == -1)
            return fmio__err(FM_E_IO, err, err_size, "%s: VIDIOC_QUERYBUF: %s", dev,
                             strerror(errno));
        void *p = v4l2_mmap(NULL, b.length, PROT_READ | PROT_WRITE, MAP_SHARED, c->fd,
                            (off_t)b.m.offset);
        if (p == MAP_FAILED)
            return fmio__err(FM_E_IO, err, err_size, "%s: mmap: %s", dev, strerror(errno));
        c->start[i] = p;
        c->length[i] = b.length;
        if (xioctl(c->fd, VIDIOC_QBUF, &b) == -1)
            return fmio__err(FM_E_IO, err, err_size, "%s: VIDIOC_QBUF: %s", dev,
                             strerror(errno));
    }
    enum v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(c->fd, VIDIOC_STREAMON, &type) == -1)
        return ioctl_failed(dev, "VIDIOC_STREAMON", errno, err, err_size);
    c->streaming = 1;
    char cc[5];
    fourcc_str(c->pixfmt, cc);
    snprintf(s->desc, sizeof s->desc, "v4l2 %s %s %dx%d %.3g fps (%s)", dev, cc, w, h, s->fps,
             (const char *)cap.card);
    return FM_OK;
}

fm_status fmio_v4l2_open(const char *device, const fmio_source_opts *opts, fmio_source **out,
                         char *err, size_t err_size)
{
    *out = NULL;
    struct stat sb;
    if (stat(device, &sb) != 0) {
        if (errno == ENOENT)
            return fmio__err(FM_E_IO, err, err_size,
                             "%s: no such device (is the camera plugged in? try ls /dev/video*)",
                             device);
        return fmio__err(FM_E_IO, err, err_size, "%s: %s", device, strerror(errno));
    }
    if (!S_ISCHR(sb.st_mode))
        return fmio__err(FM_E_UNSUPPORTED, err, err_size,
                         "%s: not a V4L2 video device (not a character device)", device);
    int fd = open(device, O_RDWR | O_NONBLOCK);
    if (fd < 0) {
        int e = errno;
        if (e == EBUSY)
            return fmio__err(FM_E_IO, err, err_size,
                             "%s: device is busy (another program is using the camera)", device);
        if (e == EACCES)
            return fmio__err(FM_E_IO, err, err_size,
                             "%s: permission denied (is the user in the 'video' group?)", device);
        return fmio__err(FM_E_IO, err, err_size, "%s: cannot open: %s", device, strerror(e));
    }
    fmio_source *s = calloc(1, sizeof *s);
    fmio__v4l2 *c = calloc(1, sizeof *c);
    if (!s || !c) {
        free(s);
        free(c);
        close(fd);
        return fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    }
    s->kind = FMIO_SOURCE_V4L2;
    s->cam = c;
    s->want = (opts && opts->want_channels == FMIO_RGB) ? 3 : 1;
    s->want_colour = opts && opts->want_colour;
    s->want_luma = opts && opts->luma_in_place;
    s->fps = (opts && opts->fps > 0) ? opts->fps : 30.0;
    snprintf(s->name, sizeof s->name, "%s", device);
    c->fd = -1;
    /* Ask the raw device first: libv4l2 would log its own message for a
     * file that is not a V4L2 device. */
    struct v4l2_capability cap0;
    memset(&cap0, 0, sizeof cap0);
    int qr;
    do
        qr = ioctl(fd, VIDIOC_QUERYCAP, &cap0);
    while (qr == -1 && errno == EINTR);
    if (qr == -1) {
        int e = errno;
        close(fd);
        fmio_source_close(s);
        if (e == ENODEV)
            return fmio__err(FM_E_IO, err, err_size, "%s: device disconnected", device);
        return fmio__err(FM_E_UNSUPPORTED, err, err_size,
                         "%s: not a V4L2 video device (VIDIOC_QUERYCAP: %s)", device,
                         strerror(e));
    }
    /* libv4l2 wraps the fd (format conversion for odd cameras); it is
     * closed through v4l2_close. */
    int vfd = v4l2_fd_open(fd, 0);
    if (vfd < 0) {
        close(fd);
        fmio_source_close(s);
        return fmio__err(FM_E_UNSUPPORTED, err, err_size, "%s: libv4l2 cannot use it: %s",
                         device, strerror(errno));
    }
    c->fd = vfd;
    fm_status st = cam_setup(s, c, device, opts, err, err_size);
    if (st) {
        fmio_source_close(s);
        return st;
    }
    *out = s;
    return FM_OK;
}

static fm_status lost(fmio_source *s, const char *what, int e, char *err, size_t err_size)
{
    s->fatal = 1;
    if (e == ENODEV || e == EIO)
        return fmio__err(FM_E_IO, err, err_size, "%s: device disconnected (%s: %s)", s->name,
                         what, strerror(e));
    return fmio__err(FM_E_IO, err, err_size, "%s: %s: %s", s->name, what, strerror(e));
}

fm_status fmio__v4l2_convert(fmio_source *s, uint32_t pixfmt, int bytesperline,
                             const uint8_t *data, size_t used, long index, char *err,
                             size_t err_size)
{
    s->jpeg = NULL;
    s->luma_in_place = 0;
    s->valid[0] = s->valid[1] = 0;
    s->valid[2] = s->valid[3] = -1; /* the whole frame */
    if (pixfmt == V4L2_PIX_FMT_MJPEG || pixfmt == V4L2_PIX_FMT_JPEG) {
        char nm[600];
        snprintf(nm, sizeof nm, "%s: frame %ld", s->name, index);
        fm_status st = fmio__jpeg_frame(s, data, used, nm, err, err_size);
        return (st && st != FM_E_NOMEM) ? FM_E_PARSE : st;
    }
    int step = pixfmt == V4L2_PIX_FMT_YUYV ? 2 : 1;
    if (pixfmt != V4L2_PIX_FMT_YUYV && pixfmt != V4L2_PIX_FMT_YUV420 &&
        pixfmt != V4L2_PIX_FMT_GREY)
        return fmio__err(FM_E_UNSUPPORTED, err, err_size, "%s: unsupported pixel format",
                         s->name);
    if (s->width < 1 || s->height < 1 || bytesperline < s->width * step)
        return fmio__err(FM_E_PARSE, err, err_size, "%s: frame %ld: bad frame geometry",
                         s->name, index);
    /* the Y plane (YU12) or the Y bytes (YUYV) of height rows */
    size_t need = (size_t)bytesperline * (size_t)(s->height - 1) + (size_t)s->width * step;
    if (used < need)
        return fmio__err(FM_E_PARSE, err, err_size,
                         "%s: frame %ld: short frame (%zu bytes, need %zu)", s->name, index, used,
                         need);
    if (s->want_luma && s->want == FMIO_GRAY && !s->want_colour) {
        /* the tracker reads Y where the driver put it (fm_image's pixel
         * step): no copy at all; image stays empty */
        fmio_image_free(&s->frame);
        s->luma.data = data;
        s->luma.width = s->width;
        s->luma.height = s->height;
        s->luma.stride = bytesperline;
        s->luma.pixel_step = step;
        s->luma_in_place = 1;
        return FM_OK;
    }
    if (!s->frame.data || s->frame.width != s->width || s->frame.height != s->height ||
        s->frame.channels != s->want) {
        fmio_image_free(&s->frame);
        fm_status st = fmio_image_alloc(&s->frame, s->width, s->height, s->want, err, err_size);
        if (st)
            return st;
    }
    /* RGB output from a raw camera format is the gray replicated: colour is
     * only wanted for snapshots, and MJPEG cameras give real colour. */
    for (int y = 0; y < s->height; y++) {
        const uint8_t *row = data + (size_t)y * (size_t)bytesperline;
        uint8_t *o = s->frame.data + (size_t)y * (size_t)s->width * (size_t)s->want;
        if (s->want == 1)
            for (int x = 0; x < s->width; x++)
                o[x] = row[x * step];
        else
            for (int x = 0; x < s->width; x++)
                o[3 * x] = o[3 * x + 1] = o[3 * x + 2] = row[x * step];
    }
    return FM_OK;
}

fm_status fmio__v4l2_next(fmio_source *s, fmio_frame *frame, char *err, size_t err_size)
{
    fmio__v4l2 *c = s->cam;
    struct v4l2_buffer b;
    s->jpeg = NULL;
    s->luma_in_place = 0;
    if (c->held) {
        c->held = 0;
        if (xioctl(c->fd, VIDIOC_QBUF, &c->held_buf) == -1)
            return lost(s, "VIDIOC_QBUF", errno, err, err_size);
    }
    for (;;) {
        fd_set fds;
        FD_ZERO(&fds);
        FD_SET(c->fd, &fds);
        struct timeval tv = {FRAME_TIMEOUT_S, 0};
        int r = select(c->fd + 1, &fds, NULL, NULL, &tv);
        if (r == -1 && errno == EINTR)
            continue; /* a signal: frames come every few ms, the caller checks its flags */
        if (r == -1)
            return lost(s, "select", errno, err, err_size);
        if (r == 0)
            return lost(s, "no frame within 5 s", ETIMEDOUT, err, err_size);
        memset(&b, 0, sizeof b);
        b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        b.memory = V4L2_MEMORY_MMAP;
        if (xioctl(c->fd, VIDIOC_DQBUF, &b) == 0)
            break;
        if (errno != EAGAIN)
            return lost(s, "VIDIOC_DQBUF", errno, err, err_size);
    }
    long index = s->index++;
    double t = (double)b.timestamp.tv_sec + 1e-6 * (double)b.timestamp.tv_usec;
    if (!c->have_t0) {
        c->t0 = t;
        c->have_t0 = 1;
    }
    frame->index = index;
    frame->time_s = t - c->t0;
    fm_status st = FM_OK;
    size_t used = b.bytesused;
    if (b.index >= (uint32_t)c->n_bufs || used > c->length[b.index]) {
        st = fmio__err(FM_E_PARSE, err, err_size, "%s: frame %ld: bad buffer from the driver",
                       s->name, index);
    } else if (b.flags & V4L2_BUF_FLAG_ERROR) {
        st = fmio__err(FM_E_PARSE, err, err_size, "%s: frame %ld: driver flagged it corrupt",
                       s->name, index);
    } else {
        st = fmio__v4l2_convert(s, c->pixfmt, c->bytesperline, c->start[b.index], used, index,
                                err, err_size);
    }
    /* a good frame's buffer goes back at the next call (held above) */
    if (st == FM_OK && b.index < (uint32_t)c->n_bufs) {
        c->held = 1;
        c->held_buf = b;
    } else if (xioctl(c->fd, VIDIOC_QBUF, &b) == -1 && st == FM_OK) {
        st = lost(s, "VIDIOC_QBUF", errno, err, err_size);
    }
    if (st == FM_E_NOMEM) {
        s->fatal = 1;
        return FM_E_IO;
    }
    if (st == FM_OK) {
        fmio__frame_finish(s, frame);
        frame->image = s->frame;
        /* raw formats (YUYV, YU12, GREY) have no colour copy: it stays empty */
        if (s->want_colour && (c->pixfmt == V4L2_PIX_FMT_MJPEG || c->pixfmt == V4L2_PIX_FMT_JPEG))
            frame->colour = s->colour;
    }
    return st;
}

void fmio__v4l2_close(fmio_source *s)
{
    fmio__v4l2 *c = s->cam;
    if (!c)
        return;
    if (c->fd >= 0) {
        if (c->streaming) {
            enum v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
            xioctl(c->fd, VIDIOC_STREAMOFF, &type);
        }
        for (int i = 0; i < c->n_bufs; i++)
            if (c->start[i])
                v4l2_munmap(c->start[i], c->length[i]);
        v4l2_close(c->fd);
    }
    free(c);
    s->cam = NULL;
}
