/*
 * version.h - the --version every tool answers the same way.
 */
#ifndef FMIO_VERSION_H
#define FMIO_VERSION_H

#include <stdio.h>

/* When argv[1] is "--version": prints "TOOL (libfm) X.Y.Z", the version of
 * the linked runtime (fm_version()), and a newline to stdout and returns 1;
 * returns 0 otherwise (argc < 2 included). tool is the program's name. */
int fmio_version_option(int argc, char **argv, const char *tool);

#endif /* FMIO_VERSION_H */
