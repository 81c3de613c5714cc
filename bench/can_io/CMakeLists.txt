autoshaper_bench(bench_can_io SOURCES bench_can_io.cpp LIBS autoshaper::can_io)
