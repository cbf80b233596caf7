/* fmtrack - track a face in a camera or video with a libfm model. */
#include <stdio.h>
#include <string.h>

int main(int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "--help") == 0) {
        printf("usage: fmtrack --model model.bin SOURCE [options]\n");
        return 0;
    }
    fprintf(stderr, "fmtrack: tracking is not built yet (waiting for the runtime)\n");
    return 1;
}
