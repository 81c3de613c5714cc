autoshaper_bench(bench_can_io SOURCES bench_can_io.cpp LIBS autoshaper::can_io)
autoshaper_bench(bench_cia402 SOURCES bench_cia402.cpp LIBS autoshaper::can_io)
