#pragma once
// The smallest bench file fogcal reads (docs/bench-file.md): the bench's name, its site, the
// stand's and the probe's URIs, every other key at its default. For the tests that add a section
// to it or spoil one of its nine lines (their messages name the line).

namespace fogcal::test {

inline constexpr const char* kMinimalBench = R"([bench]
name = "t"
[site]
latitude_deg = 45
height_m = 10
[turntable]
uri = "tcp://127.0.0.1:1502"
[probe]
uri = "tcp://127.0.0.1:4001"
)";

}  // namespace fogcal::test
