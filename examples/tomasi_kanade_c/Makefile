# The Tomasi-Kanade example of method=command (docs/comparing.md): `make` builds
# ./tomasi_kanade with the system compiler, LAPACKE and libzip (Debian: gcc make
# liblapacke-dev libzip-dev); `make OUT=PATH` builds it elsewhere.
CC ?= cc
CFLAGS ?= -O2 -Wall -Wextra -std=c11
LDLIBS = -llapacke -llapack -lzip -lm
OUT ?= tomasi_kanade

$(OUT): tomasi_kanade.c
	$(CC) $(CFLAGS) -o $@ tomasi_kanade.c $(LDLIBS)
