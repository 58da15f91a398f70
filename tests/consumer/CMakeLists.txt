# A project outside volcast's tree that uses an installed volcast the documented way:
#   find_package(volcast) and target_link_libraries(... volcast::volcast).
cmake_minimum_required(VERSION 3.25)
project(volcast_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(volcast 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE volcast::volcast)
