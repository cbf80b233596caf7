// peers/dlib_ert.cpp - the dlib peer of `make eval` (docs/results.md):
// dlib's ensemble of regression trees (Kazemi & Sullivan 2014,
// dlib::shape_predictor_trainer) trained on the same setup images as
// fmtrain, then tracking a video the way fmtrack does: the box of each frame
// is the bounding box of the previous frame's landmarks (the first frame's
// from INIT.pts).
//
//   dlib_ert train SETUP_DIR MODEL.dat
//   dlib_ert track MODEL.dat INIT.pts OUT.csv VIDEO.y4m | IMAGE...
//
// OUT.csv: frame,x0,y0,... (frames numbered from 0). A summary line goes to
// stdout: training time and model size; frames and per-frame prediction
// time (median, p99; one thread). Built by scripts/eval.sh with g++ only when libdlib-dev is installed:
//   g++ -O2 -std=c++14 peers/dlib_ert.cpp $(pkg-config --cflags --libs dlib-1)
// Trainer parameters: dlib's defaults (cascade 10, trees of depth 4, nu 0.1,
// feature pool 400) but 100 trees per level instead of 500 (500 overfit 60
// setup images: 6.4 px against 2.4 px mean RMSE on the eval's talk_office
// video, 60 MB against 13 MB), 2 threads, and each setup image is given 11
// boxes (its landmarks' box and 10 shifted/scaled by up to 10%) with
// oversampling 2 instead of one box with oversampling 20 (about the same
// number of samples). Env DLIB_ERT_CASCADE, DLIB_ERT_TREES,
// DLIB_ERT_OVERSAMPLING and DLIB_ERT_JITTER_BOXES override them.
#include <dlib/image_io.h>
#include <dlib/image_processing.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

using namespace dlib;

// Sub-pixel points are kept as doubles for the box.
static rectangle box_of(const std::vector<dpoint> &p)
{
    double x0 = 1e30, y0 = 1e30, x1 = -1e30, y1 = -1e30;
    for (const dpoint &q : p) {
        x0 = std::min(x0, q.x());
        y0 = std::min(y0, q.y());
        x1 = std::max(x1, q.x());
        y1 = std::max(y1, q.y());
    }
    return rectangle((long)std::lround(x0), (long)std::lround(y0), (long)std::lround(x1),
                     (long)std::lround(y1));
}

// An ibug .pts file; false (with a message) when unreadable or empty.
static bool read_pts_d(const std::string &path, std::vector<dpoint> &pts)
{
    std::ifstream f(path);
    if (!f) {
        std::cerr << "dlib_ert: cannot read " << path << "\n";
        return false;
    }
    std::string line;
    bool in = false;
    pts.clear();
    while (std::getline(f, line)) {
        if (line.find('{') != std::string::npos) {
            in = true;
            continue;
        }
        if (line.find('}') != std::string::npos)
            break;
        if (!in)
            continue;
        std::istringstream ss(line);
        double x, y;
        if (!(ss >> x >> y)) {
            std::cerr << "dlib_ert: " << path << ": bad point line '" << line << "'\n";
            return false;
        }
        pts.push_back(dpoint(x, y));
    }
    if (pts.empty())
        std::cerr << "dlib_ert: " << path << ": no points\n";
    return !pts.empty();
}

// Minimal Y4M reader: the luma plane of each frame.
struct y4m {
    std::FILE *f = nullptr;
    long w = 0, h = 0, chroma = 0;
    bool open(const std::string &path)
    {
        f = std::fopen(path.c_str(), "rb");
        if (!f)
            return false;
        char hdr[1024];
        if (!std::fgets(hdr, sizeof hdr, f) || std::strncmp(hdr, "YUV4MPEG2 ", 10) != 0)
            return false;
        std::string c = "420";
        std::istringstream ss(hdr + 10);
        std::string tok;
        while (ss >> tok) {
            if (tok[0] == 'W')
                w = std::atol(tok.c_str() + 1);
            else if (tok[0] == 'H')
                h = std::atol(tok.c_str() + 1);
            else if (tok[0] == 'C')
                c = tok.substr(1);
        }
        if (w <= 0 || h <= 0)
            return false;
        long cw = (w + 1) / 2, ch = (h + 1) / 2;
        if (c.compare(0, 4, "mono") == 0)
            chroma = 0;
        else if (c.compare(0, 3, "444") == 0)
            chroma = 2 * w * h;
        else if (c.compare(0, 3, "422") == 0)
            chroma = 2 * cw * h;
        else
            chroma = 2 * cw * ch;
        return true;
    }
    bool next(array2d<unsigned char> &img)
    {
        char line[256];
        if (!std::fgets(line, sizeof line, f) || std::strncmp(line, "FRAME", 5) != 0)
            return false;
        img.set_size(h, w);
        for (long y = 0; y < h; y++)
            if (std::fread(&img[y][0], 1, (size_t)w, f) != (size_t)w)
                return false;
        return chroma == 0 || std::fseek(f, chroma, SEEK_CUR) == 0;
    }
};

// An image as 8-bit luma with the integer BT.601 weights libfm's io uses
// (tools/io/image.c), not dlib's own RGB-to-gray, so that both trackers see
// the same gray levels in the setup PNGs and in the gray test video.
static bool load_luma(array2d<unsigned char> &out, const std::string &path)
{
    array2d<rgb_pixel> rgb;
    try {
        load_image(rgb, path);
    } catch (std::exception &e) {
        std::cerr << "dlib_ert: " << path << ": " << e.what() << "\n";
        return false;
    }
    out.set_size(rgb.nr(), rgb.nc());
    for (long y = 0; y < rgb.nr(); y++)
        for (long x = 0; x < rgb.nc(); x++) {
            const rgb_pixel &p = rgb[y][x];
            out[y][x] = (unsigned char)((77 * p.red + 150 * p.green + 29 * p.blue + 128) >> 8);
        }
    return true;
}

static long env_long(const char *name, long dflt)
{
    const char *v = std::getenv(name);
    return v && *v ? std::atol(v) : dflt;
}

static int train_main(int argc, char **argv)
{
    if (argc != 4) {
        std::cerr << "usage: dlib_ert train SETUP_DIR MODEL.dat\n";
        return 2;
    }
    std::string dir = argv[2];
    std::ifstream man(dir + "/manifest.tsv");
    if (!man) {
        std::cerr << "dlib_ert: cannot read " << dir << "/manifest.tsv\n";
        return 1;
    }
    std::string line;
    int img_col = -1;
    dlib::array<array2d<unsigned char>> images;
    dlib::rand rnd(1);
    const long n_jitter = env_long("DLIB_ERT_JITTER_BOXES", 10);
    const double jitter = 0.1;
    std::vector<std::vector<full_object_detection>> shapes;
    while (std::getline(man, line)) {
        if (line.empty() || line[0] == '#')
            continue;
        std::vector<std::string> cells;
        std::istringstream ss(line);
        std::string cell;
        while (std::getline(ss, cell, '\t'))
            cells.push_back(cell);
        if (img_col < 0) {
            for (size_t i = 0; i < cells.size(); i++)
                if (cells[i] == "image")
                    img_col = (int)i;
            if (img_col < 0) {
                std::cerr << "dlib_ert: " << dir << "/manifest.tsv: no image column\n";
                return 1;
            }
            continue;
        }
        std::string name = cells.at((size_t)img_col);
        std::string stem = name.substr(0, name.rfind('.'));
        std::vector<dpoint> dp;
        if (!read_pts_d(dir + "/" + stem + ".pts", dp))
            return 1;
        std::vector<point> pts;
        for (const dpoint &q : dp)
            pts.push_back(point((long)std::lround(q.x()), (long)std::lround(q.y())));
        images.resize(images.size() + 1);
        if (!load_luma(images[images.size() - 1], dir + "/" + name))
            return 1;
        // The exact landmark box and jittered ones (shift and scale up to
        // +-JITTER of the box size), so that the cascade learns to correct a
        // box taken from the previous frame's landmarks instead of feeding
        // its own error back into the next box.
        std::vector<full_object_detection> dets;
        rectangle r = box_of(dp);
        dets.push_back(full_object_detection(r, pts));
        for (long j = 0; j < n_jitter; j++) {
            double w = (double)r.width(), h = (double)r.height();
            double s = 1.0 + jitter * (2.0 * rnd.get_random_double() - 1.0);
            double cx = dcenter(r).x() + jitter * w * (2.0 * rnd.get_random_double() - 1.0);
            double cy = dcenter(r).y() + jitter * h * (2.0 * rnd.get_random_double() - 1.0);
            dets.push_back(full_object_detection(
                rectangle((long)std::lround(cx - 0.5 * s * w), (long)std::lround(cy - 0.5 * s * h),
                          (long)std::lround(cx + 0.5 * s * w), (long)std::lround(cy + 0.5 * s * h)),
                pts));
        }
        shapes.push_back(dets);
    }
    if (images.size() == 0) {
        std::cerr << "dlib_ert: " << dir << ": no shots\n";
        return 1;
    }
    shape_predictor_trainer trainer;
    trainer.set_cascade_depth((unsigned long)env_long("DLIB_ERT_CASCADE", 10));
    trainer.set_num_trees_per_cascade_level((unsigned long)env_long("DLIB_ERT_TREES", 100));
    trainer.set_oversampling_amount((unsigned long)env_long("DLIB_ERT_OVERSAMPLING", 2));
    trainer.set_num_threads(2);
    auto t0 = std::chrono::steady_clock::now();
    shape_predictor sp = trainer.train(images, shapes);
    double train_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    try {
        serialize(argv[3]) << sp;
    } catch (std::exception &e) {
        std::cerr << "dlib_ert: cannot write " << argv[3] << ": " << e.what() << "\n";
        return 1;
    }
    std::ostringstream model_bytes;
    serialize(sp, model_bytes);
    std::printf("dlib_ert: %zu setup images, %zu samples' boxes, train %.1f s, model %zu bytes\n",
                (size_t)images.size(), (size_t)(images.size() * (size_t)(n_jitter + 1)), train_s,
                model_bytes.str().size());
    return 0;
}

static int track_main(int argc, char **argv)
{
    if (argc < 6) {
        std::cerr << "usage: dlib_ert track MODEL.dat INIT.pts OUT.csv VIDEO.y4m | IMAGE...\n";
        return 2;
    }
    shape_predictor sp;
    try {
        deserialize(argv[2]) >> sp;
    } catch (std::exception &e) {
        std::cerr << "dlib_ert: " << argv[2] << ": " << e.what() << "\n";
        return 1;
    }
    argc--;
    argv++;
    std::vector<dpoint> prev;
    if (!read_pts_d(argv[2], prev) || prev.size() != sp.num_parts()) {
        std::cerr << "dlib_ert: " << argv[2] << ": not " << sp.num_parts() << " points\n";
        return 1;
    }
    std::ofstream out(argv[3]);
    out << "frame";
    for (unsigned long k = 0; k < sp.num_parts(); k++)
        out << ",x" << k << ",y" << k;
    out << "\n";
    std::vector<double> ms;
    y4m video;
    std::string first = argv[4];
    bool is_y4m = argc == 5 && first.size() > 4 && first.substr(first.size() - 4) == ".y4m";
    if (is_y4m && !video.open(first)) {
        std::cerr << "dlib_ert: " << first << ": not a Y4M file\n";
        return 1;
    }
    array2d<unsigned char> img;
    for (long fr = 0;; fr++) {
        if (is_y4m) {
            if (!video.next(img))
                break;
        } else {
            if (4 + fr >= argc)
                break;
            if (!load_luma(img, argv[4 + fr]))
                return 1;
        }
        rectangle box = box_of(prev);
        auto a = std::chrono::steady_clock::now();
        full_object_detection d = sp(img, box);
        ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count());
        out << fr;
        for (unsigned long k = 0; k < d.num_parts(); k++) {
            out << "," << d.part(k).x() << "," << d.part(k).y();
            prev[k] = dpoint(d.part(k).x(), d.part(k).y());
        }
        out << "\n";
    }
    if (ms.empty()) {
        std::cerr << "dlib_ert: no frame read\n";
        return 1;
    }
    std::sort(ms.begin(), ms.end());
    std::printf("dlib_ert: %zu frames, per frame median %.3f ms p99 %.3f ms\n", ms.size(), ms[ms.size() / 2],
                ms[std::min(ms.size() - 1, (size_t)((double)ms.size() * 0.99))]);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc >= 2 && std::string(argv[1]) == "train")
        return train_main(argc, argv);
    if (argc >= 2 && std::string(argv[1]) == "track")
        return track_main(argc, argv);
    std::cerr << "usage: dlib_ert train SETUP_DIR MODEL.dat\n"
                 "       dlib_ert track MODEL.dat INIT.pts OUT.csv VIDEO.y4m | IMAGE...\n";
    return 2;
}
