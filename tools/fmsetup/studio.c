/* studio.c - fmsetup studio (the local web page): not built yet. */
#include "fmsetup.h"

void fmsetup_studio_usage(FILE *fp)
{
    fprintf(fp, "usage: fmsetup studio DIR ... (not in this build)\n");
}

int fmsetup_studio_main(int argc, char **argv, const char *argv0)
{
    (void)argc;
    (void)argv;
    (void)argv0;
    fprintf(stderr, "fmsetup: studio: not in this build\n");
    return 4;
}
