// Files the host writes (the --log candump log, the event log): created, never reused.
#pragma once

#include <fstream>
#include <string>

namespace autoshaper::host {

// Opens `path` for writing as a new file: O_CREAT | O_EXCL | O_NOFOLLOW (an existing file or
// a symlink planted at the name is refused, not followed or overwritten), mode 0640 whatever
// the umask. Throws HostError naming `what` and the reason.
void open_private_file(std::ofstream& out, const std::string& path, const std::string& what);

}  // namespace autoshaper::host
