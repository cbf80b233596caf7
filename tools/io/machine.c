/* What benchmarks print about the machine; see machine.h. */
#include "machine.h"

#include <stdio.h>
#include <string.h>
#include <unistd.h>

void fmio_cpu_model(char *out, size_t n)
{
    if (n == 0)
        return;
    snprintf(out, n, "unknown CPU");
    FILE *f = fopen("/proc/cpuinfo", "r");
    if (!f)
        return;
    char line[512];
    while (fgets(line, sizeof line, f)) {
        /* x86: "model name"; some ARM kernels: "Processor" or "CPU part" only */
        if (!strncmp(line, "model name", 10) || !strncmp(line, "Processor", 9)) {
            char *c = strchr(line, ':');
            if (c) {
                c++;
                while (*c == ' ' || *c == '\t')
                    c++;
                snprintf(out, n, "%s", c);
                out[strcspn(out, "\n")] = 0;
            }
            break;
        }
    }
    fclose(f);
}

void fmio_print_machine(FILE *f)
{
    char model[256];
    fmio_cpu_model(model, sizeof model);
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    fprintf(f, "machine: %s, %ld logical CPUs\n", model, n > 0 ? n : 0L);
}
