/* defer.c - responses produced on another thread (render workers, scene
 * loaders) for a connection parked with MHD_suspend_connection, and the watcher
 * that notices a parked client hanging up (MHD itself cannot see it then). */
#include <errno.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <time.h>

#include <microhttpd.h>

#include "srv.h"

#define WATCH_PERIOD_MS 20

struct srv_watch {
    pthread_mutex_t lock;
    pthread_cond_t cond;
    srv_defer *head;
    int count;
    int stop;
    pthread_t tid;
};

srv_defer *srv_defer_new(atomic_int *cancel)
{
    srv_defer *d = calloc(1, sizeof *d);
    if (!d)
        return NULL;
    pthread_mutex_init(&d->lock, NULL);
    atomic_init(&d->refs, 1);
    api_response_init(&d->resp);
    d->cancel = cancel;
    d->fd = -1;
    return d;
}

void srv_defer_retain(srv_defer *d) { atomic_fetch_add(&d->refs, 1); }

void srv_defer_release(srv_defer *d)
{
    if (!d || atomic_fetch_sub(&d->refs, 1) != 1)
        return;
    api_response_free(&d->resp);
    pthread_mutex_destroy(&d->lock);
    free(d);
}

/* Unlinks d from its watcher; caller holds d->lock. */
static void watch_remove(srv_defer *d)
{
    srv_watch *w = d->watch;
    if (!w)
        return;
    pthread_mutex_lock(&w->lock);
    if (d->wprev)
        d->wprev->wnext = d->wnext;
    else
        w->head = d->wnext;
    if (d->wnext)
        d->wnext->wprev = d->wprev;
    d->wnext = d->wprev = NULL;
    w->count--;
    pthread_mutex_unlock(&w->lock);
    d->watch = NULL;
}

void srv_defer_complete(srv_defer *d, api_response *resp)
{
    pthread_mutex_lock(&d->lock);
    if (d->done) {
        pthread_mutex_unlock(&d->lock);
        api_response_free(resp);
        return;
    }
    api_response_move(&d->resp, resp);
    d->done = 1;
    d->cancel = NULL; /* the job it pointed into may be freed from now on */
    if (d->suspended) {
        watch_remove(d);
        d->suspended = 0;
        /* Under d->lock, so it cannot overtake the suspend in srv_defer_suspend. */
        MHD_resume_connection(d->conn);
    }
    pthread_mutex_unlock(&d->lock);
}

int srv_defer_suspend(srv_defer *d, void *conn, int fd, srv_watch *w)
{
    pthread_mutex_lock(&d->lock);
    if (d->done) {
        pthread_mutex_unlock(&d->lock);
        return 0;
    }
    d->conn = conn;
    d->fd = fd;
    d->suspended = 1;
    MHD_suspend_connection(conn);
    if (w) {
        pthread_mutex_lock(&w->lock);
        d->watch = w;
        d->wprev = NULL;
        d->wnext = w->head;
        if (w->head)
            w->head->wprev = d;
        w->head = d;
        w->count++;
        pthread_mutex_unlock(&w->lock);
    }
    pthread_mutex_unlock(&d->lock);
    return 1;
}

int srv_defer_take(srv_defer *d, api_response *out)
{
    pthread_mutex_lock(&d->lock);
    int done = d->done;
    if (done)
        api_response_move(out, &d->resp);
    pthread_mutex_unlock(&d->lock);
    return done;
}

/* Nonzero if the peer of fd has closed or reset the connection. Data it sent
 * ahead (pipelining) is left in place and counts as alive. */
static int peer_gone(int fd)
{
    char c;
    ssize_t n = recv(fd, &c, 1, MSG_PEEK | MSG_DONTWAIT);
    if (n == 0)
        return 1;
    if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
        return 1;
    return 0;
}

static void *watch_main(void *arg)
{
    srv_watch *w = arg;
    pthread_mutex_lock(&w->lock);
    while (!w->stop) {
        /* A deferral in the list is suspended and not completed, so its fd is
         * open and its cancel flag points into a live job: raising the flag
         * takes no other lock. */
        for (srv_defer *d = w->head; d; d = d->wnext)
            if (d->cancel && d->fd >= 0 && peer_gone(d->fd)) {
                atomic_store(d->cancel, 1);
                d->fd = -1; /* once is enough */
            }
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        ts.tv_nsec += WATCH_PERIOD_MS * 1000000L;
        if (ts.tv_nsec >= 1000000000L) {
            ts.tv_sec++;
            ts.tv_nsec -= 1000000000L;
        }
        pthread_cond_timedwait(&w->cond, &w->lock, &ts);
    }
    pthread_mutex_unlock(&w->lock);
    return NULL;
}

srv_watch *srv_watch_start(void)
{
    srv_watch *w = calloc(1, sizeof *w);
    if (!w)
        return NULL;
    pthread_mutex_init(&w->lock, NULL);
    pthread_cond_init(&w->cond, NULL);
    if (pthread_create(&w->tid, NULL, watch_main, w) != 0) {
        pthread_cond_destroy(&w->cond);
        pthread_mutex_destroy(&w->lock);
        free(w);
        return NULL;
    }
    return w;
}

void srv_watch_stop(srv_watch *w)
{
    if (!w)
        return;
    pthread_mutex_lock(&w->lock);
    w->stop = 1;
    pthread_cond_signal(&w->cond);
    pthread_mutex_unlock(&w->lock);
    pthread_join(w->tid, NULL);
    pthread_cond_destroy(&w->cond);
    pthread_mutex_destroy(&w->lock);
    free(w);
}

int srv_watch_count(srv_watch *w)
{
    pthread_mutex_lock(&w->lock);
    int n = w->count;
    pthread_mutex_unlock(&w->lock);
    return n;
}
