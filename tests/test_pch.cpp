// The object that owns the tests' precompiled header (tests/CMakeLists.txt, FOGCAL_TEST_PCH).
