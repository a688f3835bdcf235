// A progress bar on stderr for long commands, and Ctrl-C turned into cancellation.
#pragma once

#include <string>

#include "core/mesh_stream.h"

namespace meshpipe {

/// A progress callback that draws a bar labelled `label` on stderr when stderr is a terminal
/// (and nothing otherwise), and returns false once Ctrl-C was pressed (see
/// install_interrupt_handler), so that the operation cancels cleanly.
ProgressFn terminal_progress(const std::string& label);

/// Make SIGINT set a flag that terminal_progress() callbacks report as cancellation; a second
/// Ctrl-C kills the process at once.
void install_interrupt_handler();

/// True once SIGINT was received.
bool interrupted();

}  // namespace meshpipe
