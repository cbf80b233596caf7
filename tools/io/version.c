/* version.c - the tools' --version (tools/io/version.h). */
#include "version.h"

#include <string.h>

#include "fm.h"

int fmio_version_option(int argc, char **argv, const char *tool)
{
    if (argc < 2 || strcmp(argv[1], "--version") != 0)
        return 0;
    /* The runtime's version, not the header's: a tool linked against another
     * libfm says so. Every tool is built from the same tree as the runtime. */
    printf("%s (libfm) %s\n", tool, fm_version());
    return 1;
}
