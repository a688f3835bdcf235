// The `meshpipe` command line: parses arguments and calls the library. No logic of its own.
#pragma once

namespace meshpipe {

/// Run the command line; returns the process exit code (0 ok, 1 error, 2 usage, 130 cancelled).
int run_cli(int argc, char** argv);

}  // namespace meshpipe
