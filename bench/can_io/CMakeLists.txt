autoshaper_bench(bench_cia402 SOURCES bench_cia402.cpp LIBS autoshaper::can_io)
