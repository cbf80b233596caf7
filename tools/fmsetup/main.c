/*
 * fmsetup - make a setup directory for fmtrain (docs/setup-directory.md).
 *
 *   fmsetup capture DIR --source SRC ...   the protocol's shots from a camera (capture.c)
 *   fmsetup label [options] DIR            every shot's landmarks automatically (label.c)
 *   fmsetup calibrate [options] FACE.fmf -o CAL.txt
 *                                          the predictor's offsets from the face model's
 *                                          landmark definitions, for label (calibrate.c)
 *   fmsetup studio DIR [--source SRC] ...  both, and fmtrain, in a local web page (studio.c)
 *   fmsetup --version
 */
#include <stdio.h>
#include <string.h>

#include "fmsetup.h"
#include "io/version.h"

static void usage(FILE *fp)
{
    fprintf(fp, "usage: fmsetup capture DIR --source SRC [options]\n"
                "       fmsetup label [options] DIR\n"
                "       fmsetup calibrate [options] FACE.fmf -o CAL.txt\n"
                "       fmsetup studio DIR [--source SRC] [options]\n"
                "       fmsetup --version\n"
                "\n"
                "A user's setup directory for fmtrain: capture the 60 setup shots of the\n"
                "protocol (instructions and a countdown per shot), place their landmarks\n"
                "automatically and list the ones to correct (calibrated to the face model's\n"
                "landmark definitions by a file of calibrate), or do both (and train) in a\n"
                "local web page. 'fmsetup COMMAND --help' for each command's options.\n\n");
    fmsetup_capture_usage(fp);
    fprintf(fp, "\n");
    fmsetup_label_usage(fp);
    fprintf(fp, "\n");
    fmsetup_calibrate_usage(fp);
    fprintf(fp, "\n");
    fmsetup_studio_usage(fp);
}

int main(int argc, char **argv)
{
    if (fmio_version_option(argc, argv, "fmsetup"))
        return 0;
    if (argc >= 2 && (!strcmp(argv[1], "-h") || !strcmp(argv[1], "--help"))) {
        usage(stdout);
        return 0;
    }
    if (argc >= 2 && !strcmp(argv[1], "label"))
        return fmsetup_label_main(argc, argv);
    if (argc >= 2 && !strcmp(argv[1], "calibrate"))
        return fmsetup_calibrate_main(argc, argv);
    if (argc >= 2 && !strcmp(argv[1], "capture"))
        return fmsetup_capture_main(argc, argv);
    if (argc >= 2 && !strcmp(argv[1], "studio"))
        return fmsetup_studio_main(argc, argv, argv[0]);
    if (argc >= 2)
        fprintf(stderr, "fmsetup: unknown command '%s'\n", argv[1]);
    usage(stderr);
    return 2;
}
