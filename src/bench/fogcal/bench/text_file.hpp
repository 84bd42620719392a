#pragma once
// Reading a whole input file (a plan, a bench file, a register map, a coefficient file) as text,
// for the parsers that take the text and its source name.

#include <string>
#include <string_view>

namespace fogcal::bench {

/// The bytes of `path`, unchanged. Throws InputError "PATH: cannot open WHAT" (e.g. "plan file")
/// if it cannot be opened.
std::string read_text_file(const std::string& path, std::string_view what);

}  // namespace fogcal::bench
