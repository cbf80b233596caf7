/* fmeval subcommands other than compare (tools/fmeval/main.c). Each takes
 * argv[0] = the subcommand name and returns the exit status. */
#ifndef FMEVAL_H
#define FMEVAL_H

int fmeval_plot_main(int argc, char **argv);
int fmeval_face_main(int argc, char **argv);
int fmeval_pts_csv_main(int argc, char **argv);

#endif
