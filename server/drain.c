/* drain.c - closing gracefully a connection answered before its body was
 * read (a 413 on Content-Length, a 401, a 415). Closing a TCP socket with
 * unread data in it sends a reset, and a client still sending then sees a
 * broken pipe instead of the answer waiting in its receive buffer. So the
 * answer goes out with "Connection: close", and once libmicrohttpd is done
 * with the connection its socket (kept open by a dup) has its write side shut
 * down and is read and discarded until the client closes, for a bounded time
 * and byte count, on this one thread; only then is it closed. */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "core/dapple.h"
#include "srv.h"

typedef struct drain_fd {
    int fd;
    double deadline;
    size_t bytes;
} drain_fd;

struct srv_drain {
    pthread_mutex_t lock;
    pthread_cond_t added; /* a socket to drain, or stop */
    pthread_t tid;
    int stop;
    drain_fd fds[SRV_DRAIN_MAX];
    int n;
};

static void *drain_main(void *arg)
{
    srv_drain *d = arg;
    static char sink[1 << 16];
    for (;;) {
        struct pollfd p[SRV_DRAIN_MAX];
        pthread_mutex_lock(&d->lock);
        while (!d->stop && d->n == 0)
            pthread_cond_wait(&d->added, &d->lock);
        int stop = d->stop;
        nfds_t n = d->n > 0 && d->n <= SRV_DRAIN_MAX ? (nfds_t)d->n : 0;
        for (nfds_t i = 0; i < n; i++)
            p[i] = (struct pollfd){d->fds[i].fd, POLLIN, 0};
        pthread_mutex_unlock(&d->lock);
        if (stop)
            break;
        /* Sockets added meanwhile are picked up within a poll timeout; the kernel holds their data. */
        poll(p, n, 20);
        double now = dp_now_seconds();
        pthread_mutex_lock(&d->lock);
        for (nfds_t i = 0; i < n; i++) {
            drain_fd *f = &d->fds[i];
            int done = now >= f->deadline || (p[i].revents & (POLLERR | POLLNVAL));
            while (!done && (p[i].revents & (POLLIN | POLLHUP))) {
                ssize_t r = recv(f->fd, sink, sizeof sink, MSG_DONTWAIT);
                if (r > 0) {
                    f->bytes += (size_t)r;
                    done = f->bytes > SRV_DRAIN_BYTES;
                    continue;
                }
                done = r == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR);
                break;
            }
            if (done) {
                close(f->fd);
                f->fd = -1;
            }
        }
        int w = 0;
        for (int i = 0; i < d->n; i++)
            if (d->fds[i].fd >= 0)
                d->fds[w++] = d->fds[i];
        d->n = w;
        pthread_mutex_unlock(&d->lock);
    }
    pthread_mutex_lock(&d->lock);
    for (int i = 0; i < d->n; i++)
        close(d->fds[i].fd);
    d->n = 0;
    pthread_mutex_unlock(&d->lock);
    return NULL;
}

srv_drain *srv_drain_start(void)
{
    srv_drain *d = calloc(1, sizeof *d);
    if (!d)
        return NULL;
    pthread_mutex_init(&d->lock, NULL);
    pthread_cond_init(&d->added, NULL);
    if (pthread_create(&d->tid, NULL, drain_main, d) != 0) {
        pthread_cond_destroy(&d->added);
        pthread_mutex_destroy(&d->lock);
        free(d);
        return NULL;
    }
    return d;
}

void srv_drain_add(srv_drain *d, int fd)
{
    int nfd = fd >= 0 ? fcntl(fd, F_DUPFD_CLOEXEC, 0) : -1;
    if (nfd < 0)
        return;
    /* The answer is in the socket already: FIN after it, then read what still comes. */
    shutdown(nfd, SHUT_WR);
    pthread_mutex_lock(&d->lock);
    if (d->n < SRV_DRAIN_MAX && !d->stop) {
        d->fds[d->n++] = (drain_fd){nfd, dp_now_seconds() + SRV_DRAIN_SECONDS, 0};
        nfd = -1;
        pthread_cond_signal(&d->added);
    }
    pthread_mutex_unlock(&d->lock);
    if (nfd >= 0)
        close(nfd); /* too many at once: those get the reset */
}

void srv_drain_stop(srv_drain *d)
{
    if (!d)
        return;
    pthread_mutex_lock(&d->lock);
    d->stop = 1;
    pthread_cond_signal(&d->added);
    pthread_mutex_unlock(&d->lock);
    pthread_join(d->tid, NULL);
    pthread_cond_destroy(&d->added);
    pthread_mutex_destroy(&d->lock);
    free(d);
}
