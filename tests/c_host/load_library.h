/* LOAD(path) / SYM(library, name): a shared library and its symbols, through dlopen on Linux
 * and LoadLibrary on Windows (the C hosts here that build with gcc and mingw). */
#ifndef MDOF_TEST_LOAD_LIBRARY_H
#define MDOF_TEST_LOAD_LIBRARY_H
#ifdef _WIN32
#include <windows.h>
#define LOAD(p) (void *)LoadLibraryA(p)
#define SYM(h, n) (void *)GetProcAddress((HMODULE)(h), n)
#else
#include <dlfcn.h>
#define LOAD(p) dlopen(p, RTLD_NOW | RTLD_LOCAL)
#define SYM(h, n) dlsym(h, n)
#endif
#endif
