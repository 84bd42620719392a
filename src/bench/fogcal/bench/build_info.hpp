#pragma once
// What built this fogcal: recorded in the run store and in every file fogcal writes.

namespace fogcal::bench {

/// fogcal's version (the CMake project version), e.g. "0.1.0".
const char* software_version();
/// The git commit the build was configured from (40 hex digits), or "unknown" outside git.
const char* git_commit();

}  // namespace fogcal::bench
