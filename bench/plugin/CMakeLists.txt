autoshaper_bench(bench_plugin SOURCES bench_plugin.cpp LIBS autoshaper::plugin_core)
