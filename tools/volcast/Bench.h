#pragma once
#include "Cli.h"

namespace volcast::cli {
/// volcast bench convert: conversion throughput, peak memory and bytes written against the
/// time of only reading the input (the I/O floor), on generated uint16 volumes.
int runBench(const Args& args);
}  // namespace volcast::cli
