/*
 * machine.h - what benchmarks print about the machine they ran on.
 */
#ifndef FMIO_MACHINE_H
#define FMIO_MACHINE_H

#include <stddef.h>
#include <stdio.h>

/* The CPU's model name from /proc/cpuinfo (the first "model name" line),
 * or "unknown CPU"; always NUL-terminated within n bytes (n >= 1). */
void fmio_cpu_model(char *out, size_t n);

/* Print "machine: MODEL, N logical CPUs" and a newline to f. */
void fmio_print_machine(FILE *f);

#endif /* FMIO_MACHINE_H */
