#include "tools/cli.h"

int main(int argc, char** argv) {
  return meshpipe::run_cli(argc, argv);
}
