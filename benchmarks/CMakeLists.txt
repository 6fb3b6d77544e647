# Google Benchmark micro-benchmarks of the kernels (benchmarks/*_bench.cpp).
# End-to-end, side-by-side comparisons run through `tessera bench` and the
# scripts in this folder (bench_*.sh), which also record peak RSS.
find_package(benchmark REQUIRED)
