// detect_dlib.cpp - detect.h with dlib: the HOG frontal face detector
// (dlib::get_frontal_face_detector) and a shape predictor in dlib's format
// (dlib::shape_predictor). Compiled only when pkg-config finds dlib-1 (see
// the Makefile's FM_DLIB); detect_none.c stands in otherwise. Every dlib
// call is inside try/catch: no C++ exception crosses into the C tools.
#include "detect.h"

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <dlib/image_transforms.h>
#include <dlib/serialize.h>

#include <cstdarg>
#include <cmath>
#include <cstdio>
#include <new>
#include <string>

// Detections down to this score are kept (dlib's own threshold is 0): the
// frontal detector scores strongly turned heads of a setup's head-rotation
// shots at -0.2..0 (two of 60 fmsynth shots of seed 7), and a wrong face is
// what the suspect-label check and fmtrack's start verification catch.
#define FMD_MIN_SCORE -0.5

struct fmd_detector {
    dlib::frontal_face_detector detector;
    dlib::shape_predictor predictor;
    int mirror, boxes; // fmd_set_refine
};

// iBUG's left-right map: point k of a face is point ibug_mirror(k) of its
// mirror image (the jaw, brows, nostrils, eyes and lips swap sides; the
// nose bridge, nose tip, lip and chin centres map to themselves).
static int ibug_mirror(int k)
{
    static const signed char eye[12] = {45, 44, 43, 42, 47, 46, 39, 38, 37, 36, 41, 40};
    static const signed char mouth[20] = {54, 53, 52, 51, 50, 49, 48, 59, 58, 57, 56, 55,
                                          64, 63, 62, 61, 60, 67, 66, 65};
    if (k <= 16)
        return 16 - k;
    if (k <= 26)
        return 43 - k; // 17 <-> 26
    if (k <= 30)
        return k;
    if (k <= 35)
        return 66 - k; // 31 <-> 35
    if (k <= 47)
        return eye[k - 36];
    return mouth[k - 48];
}

// Box j of fmd_set_refine's list around r (j = 0: r itself, exactly: the
// predictor's own points are the default).
static dlib::rectangle refine_box(const dlib::rectangle &r, int j)
{
    static const double scale[FMD_MAX_BOXES] = {1, 0.95, 1.05, 1, 1, 1, 1, 0.9, 1.1};
    static const double dx[FMD_MAX_BOXES] = {0, 0, 0, -0.04, 0.04, 0, 0, 0, 0};
    static const double dy[FMD_MAX_BOXES] = {0, 0, 0, 0, 0, -0.04, 0.04, 0, 0};
    if (j == 0)
        return r;
    double w = (double)(r.right() - r.left()), h = (double)(r.bottom() - r.top());
    double cx = 0.5 * (r.left() + r.right()) + dx[j] * w;
    double cy = 0.5 * (r.top() + r.bottom()) + dy[j] * h;
    double hw = 0.5 * scale[j] * w, hh = 0.5 * scale[j] * h;
    return dlib::rectangle((long)std::lround(cx - hw), (long)std::lround(cy - hh),
                           (long)std::lround(cx + hw), (long)std::lround(cy + hh));
}

// The mean of the predictions of fmd_set_refine's boxes (and mirrors)
// around r, in img's pixels, into pts.
static void predict_points(fmd_detector *d, const dlib::array2d<unsigned char> &img,
                           const dlib::rectangle &r, double *pts)
{
    for (int k = 0; k < 2 * FMD_N_POINTS; k++)
        pts[k] = 0;
    dlib::array2d<unsigned char> flipped;
    if (d->mirror)
        dlib::flip_image_left_right(img, flipped);
    const long w1 = img.nc() - 1; // x -> w1 - x mirrors a column
    int n = 0;
    for (int j = 0; j < d->boxes; j++) {
        dlib::rectangle b = refine_box(r, j);
        dlib::full_object_detection s = d->predictor(img, b);
        for (int k = 0; k < FMD_N_POINTS; k++) {
            pts[2 * k] += s.part(k).x();
            pts[2 * k + 1] += s.part(k).y();
        }
        n++;
        if (!d->mirror)
            continue;
        dlib::rectangle fb(w1 - b.right(), b.top(), w1 - b.left(), b.bottom());
        dlib::full_object_detection m = d->predictor(flipped, fb);
        for (int k = 0; k < FMD_N_POINTS; k++) {
            int q = ibug_mirror(k);
            pts[2 * k] += w1 - m.part(q).x();
            pts[2 * k + 1] += m.part(q).y();
        }
        n++;
    }
    for (int k = 0; k < 2 * FMD_N_POINTS; k++)
        pts[k] /= n;
}

extern "C" fm_status fmd_set_refine(fmd_detector *d, int mirror, int boxes)
{
    if (!d || (mirror != 0 && mirror != 1) || boxes < 1 || boxes > FMD_MAX_BOXES)
        return FM_E_ARG;
    d->mirror = mirror;
    d->boxes = boxes;
    return FM_OK;
}

static fm_status fmd_err(fm_status st, char *err, size_t err_size, const char *fmt, ...)
{
    if (err && err_size) {
        va_list ap;
        va_start(ap, fmt);
        std::vsnprintf(err, err_size, fmt, ap);
        va_end(ap);
    }
    return st;
}

extern "C" int fmd_available(void) { return 1; }

extern "C" fm_status fmd_open(const char *predictor, fmd_detector **out, char *err, size_t err_size)
{
    if (!out)
        return fmd_err(FM_E_ARG, err, err_size, "fmd_open: no output pointer");
    *out = nullptr;
    const char *path = predictor ? predictor : FMD_DEFAULT_PREDICTOR;
    std::FILE *probe = std::fopen(path, "rb");
    if (!probe)
        return fmd_err(FM_E_IO, err, err_size,
                       "%s: cannot open the landmark predictor (Debian: apt-get install "
                       "libdlib-data, or --predictor FILE)",
                       path);
    std::fclose(probe);
    fmd_detector *d = new (std::nothrow) fmd_detector;
    if (!d)
        return fmd_err(FM_E_NOMEM, err, err_size, "out of memory");
    try {
        d->mirror = 0;
        d->boxes = 1;
        d->detector = dlib::get_frontal_face_detector();
        dlib::deserialize(path) >> d->predictor;
    } catch (std::bad_alloc &) {
        delete d;
        return fmd_err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    } catch (std::exception &e) {
        delete d;
        return fmd_err(FM_E_IO, err, err_size, "%s: not a dlib shape predictor (%s)", path,
                       e.what());
    }
    if (d->predictor.num_parts() != FMD_N_POINTS) {
        unsigned long n = d->predictor.num_parts();
        delete d;
        return fmd_err(FM_E_PARSE, err, err_size,
                       "%s: a predictor of %lu points; a %d-point (iBUG) one is needed", path, n,
                       FMD_N_POINTS);
    }
    *out = d;
    return FM_OK;
}

extern "C" void fmd_close(fmd_detector *d) { delete d; }

// The best detection in img, false if none. img is the frame resized by
// dlib::resize_image, which maps output pixel (x, y) to input (x sx, y sy):
// the box and points are mapped back with sx, sy (1 at the frame's size).
static bool best_face(fmd_detector *d, const dlib::array2d<unsigned char> &img, double sx,
                      double sy, fmd_face *face)
{
    std::vector<dlib::rect_detection> dets;
    d->detector(img, dets, FMD_MIN_SCORE);
    if (dets.empty())
        return false;
    size_t best = 0;
    for (size_t i = 1; i < dets.size(); i++)
        if (dets[i].detection_confidence > dets[best].detection_confidence)
            best = i;
    const dlib::rectangle &r = dets[best].rect;
    face->box[0] = (float)(r.left() * sx);
    face->box[1] = (float)(r.top() * sy);
    face->box[2] = (float)(r.width() * sx);
    face->box[3] = (float)(r.height() * sy);
    face->score = (float)dets[best].detection_confidence;
    // dlib's pixel (x, y) is the centre of column x, row y: fm.h's convention.
    double pts[2 * FMD_N_POINTS];
    predict_points(d, img, r, pts);
    for (int k = 0; k < FMD_N_POINTS; k++) {
        face->pts[2 * k] = (float)(pts[2 * k] * sx);
        face->pts[2 * k + 1] = (float)(pts[2 * k + 1] * sy);
    }
    return true;
}

extern "C" fm_status fmd_find(fmd_detector *d, const fm_image *image, int upsample_below,
                              fmd_face *face, int *found, char *err, size_t err_size)
{
    if (!d || !face || !found)
        return fmd_err(FM_E_ARG, err, err_size, "fmd_find: NULL argument");
    *found = 0;
    if (!image || fm_image_check(image) != FM_OK)
        return fmd_err(FM_E_IMAGE, err, err_size, "fmd_find: invalid image");
    try {
        dlib::array2d<unsigned char> img(image->height, image->width);
        for (int y = 0; y < image->height; y++) {
            const uint8_t *row = image->data + (ptrdiff_t)y * image->stride;
            for (int x = 0; x < image->width; x++)
                img[y][x] = row[(ptrdiff_t)x * image->pixel_step];
        }
        *found = best_face(d, img, 1.0, 1.0, face);
        int longest = image->width > image->height ? image->width : image->height;
        // A small frame's face may be under the 80 px window: look again at
        // twice the size unless a sure (score >= 0) face was found already.
        if (longest <= upsample_below && !(*found && face->score >= 0)) {
            dlib::array2d<unsigned char> up(2L * image->height, 2L * image->width);
            dlib::resize_image(img, up);
            fmd_face f2;
            if (best_face(d, up, (image->width - 1) / (2.0 * image->width - 1),
                          (image->height - 1) / (2.0 * image->height - 1), &f2) &&
                (!*found || f2.score > face->score)) {
                *face = f2;
                *found = 1;
            }
        }
    } catch (std::bad_alloc &) {
        return fmd_err(FM_E_NOMEM, err, err_size, "face detection: out of memory");
    } catch (std::exception &e) {
        return fmd_err(FM_E_ARG, err, err_size, "face detection failed: %s", e.what());
    }
    return FM_OK;
}
